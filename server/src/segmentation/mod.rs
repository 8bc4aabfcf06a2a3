//! Camera segmentation for frames that arrive without masks: a user's YOLO-seg ONNX model
//! run through ONNX Runtime (loaded at run time: `onnx_runtime.rs`), the letterbox it is fed
//! (`letterbox.rs`), the decoding of its outputs into instances and a label image in the
//! frame's own pixels (`decode.rs`, ALGORITHM.md §4), the model's checks (`yolo_model.rs`)
//! and a session's bounded pool of model instances (`segmenter.rs`).

mod decode;
mod letterbox;
pub mod onnx_runtime;
mod segmenter;
mod yolo_model;

pub use decode::{
    DecodeError, DecodeParams, Instance, MASK_COEFFICIENTS, OutputLayout, Segmentation, decode,
};
pub use letterbox::{Letterbox, PAD_VALUE};
pub use onnx_runtime::{ExecutionProvider, OnnxSettings, RuntimeError};
pub use segmenter::{Reply, Segmenter, SegmenterError};
pub use yolo_model::{ModelError, ModelInfo, YoloSegModel, dynamic_input, parse_imgsz, parse_names};
