//! Camera segmentation for frames that arrive without masks: the letterbox a YOLO-seg
//! model is fed, and the decoding of its outputs into instances and a label image in the
//! frame's own pixels (ALGORITHM.md §4). Running the model itself (ONNX Runtime) comes
//! with the segmentation issue's runtime work; nothing here depends on it.

mod decode;
mod letterbox;

pub use decode::{
    DecodeError, DecodeParams, Instance, MASK_COEFFICIENTS, OutputLayout, Segmentation, decode,
};
pub use letterbox::{Letterbox, PAD_VALUE};
