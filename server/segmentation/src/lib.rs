//! Camera segmentation for frames that arrive without masks: a user's YOLO-seg ONNX model
//! run through ONNX Runtime (loaded at run time: `onnx_runtime.rs`), the letterbox it is fed
//! (`letterbox.rs`), the decoding of its outputs into instances and a label image in the
//! frame's own pixels (`decode.rs`, ALGORITHM.md §4), the model's checks (`yolo_model.rs`)
//! and a session's bounded pool of model instances (`segmenter.rs`).
//!
//! What it may depend on: `seamap-core` (images and label masks) and `ort`, with the
//! runtime library loaded at run time (`ORT_DYLIB_PATH`). Used by the server's sessions
//! and the client's local `eval --segmentation onnx:<model>`.
//!
//! ```
//! use seamap_segmentation::Letterbox;
//! // A 960 × 540 frame into a 640 × 640 input: scaled by 2/3, padded above and below.
//! let letterbox = Letterbox::fit((960, 540), (640, 640));
//! let (x, y) = letterbox.to_input(480.0, 270.0);
//! assert!((x - 320.0).abs() < 1.0 && (y - 320.0).abs() < 1.0);
//! let (u, v) = letterbox.to_source(x, y);
//! assert!((u - 480.0).abs() < 1e-9 && (v - 270.0).abs() < 1e-9);
//! ```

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
