//! A user's YOLOv8 / YOLO11 segmentation export (Ultralytics ONNX) run through ONNX
//! Runtime: its metadata and interface checked when it is opened, then letterbox → run →
//! decode for each frame (FORMATS.md, "YOLOv8 / YOLO11 segmentation").

use std::path::{Path, PathBuf};

use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::{Tensor, ValueType};

use crate::{
    DecodeParams, ExecutionProvider, Letterbox, MASK_COEFFICIENTS, OnnxSettings, OutputLayout, Segmentation,
    decode, onnx_runtime,
};
use seamap_core::sensors::RgbImage;

/// A model that could not be opened or run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("segmentation model {}: {reason}", path.display())]
pub struct ModelError {
    /// The model file.
    pub path: PathBuf,
    /// What was wrong.
    pub reason: String,
}

/// What the model's metadata and interface say.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelInfo {
    /// Class names by index (`names`).
    pub names: Vec<String>,
    /// Inference size `(width, height)` (`imgsz`, 640 × 640 when absent).
    pub imgsz: (u32, u32),
    /// Largest stride (`stride`, 32 when absent): dynamic inputs are padded to it.
    pub stride: u32,
    /// The input's fixed `(width, height)`, or `None` when both are dynamic.
    pub fixed_input: Option<(u32, u32)>,
    /// The input's name (`images` in Ultralytics exports).
    pub input_name: String,
}

/// One model instance (a session of its own: `run` needs it exclusively).
#[derive(Debug)]
pub struct YoloSegModel {
    path: PathBuf,
    session: Session,
    info: ModelInfo,
}

impl YoloSegModel {
    /// Loads the runtime if needed, opens the model and checks it.
    pub fn open(path: &Path, settings: &OnnxSettings) -> Result<Self, ModelError> {
        let fail = |reason: String| ModelError {
            path: path.to_owned(),
            reason,
        };
        let environment = onnx_runtime::environment(settings).map_err(|e| fail(e.to_string()))?;
        if !path.is_file() {
            return Err(fail("no such file".into()));
        }
        let builder = Session::builder(&environment).map_err(|e| fail(e.to_string()))?;
        let builder = builder
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| fail(e.to_string()))?
            .with_intra_threads(settings.intra_op_threads.max(1))
            .map_err(|e| fail(e.to_string()))?;
        let mut builder = match settings.execution_provider {
            ExecutionProvider::Cpu => builder,
            ExecutionProvider::Cuda => builder
                .with_execution_providers([ort::ep::CUDA::default().build().error_on_failure()])
                .map_err(|e| fail(format!("CUDA execution provider: {e}")))?,
            ExecutionProvider::TensorRt => builder
                .with_execution_providers([ort::ep::TensorRT::default().build().error_on_failure()])
                .map_err(|e| fail(format!("TensorRT execution provider: {e}")))?,
        };
        let session = builder.commit_from_file(path).map_err(|e| fail(e.to_string()))?;
        let info = inspect(&session).map_err(fail)?;
        tracing::info!(model = %path.display(), classes = ?info.names, imgsz = ?info.imgsz, "segmentation model opened");
        Ok(Self {
            path: path.to_owned(),
            session,
            info,
        })
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What the model is.
    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// The letterbox a frame of `source` size is fed through.
    pub fn letterbox_for(&self, source: (u32, u32)) -> Letterbox {
        let input = self
            .info
            .fixed_input
            .unwrap_or_else(|| dynamic_input(source, self.info.imgsz, self.info.stride));
        Letterbox::fit(source, input)
    }

    /// Segments one frame: instances and a label image in the frame's pixels.
    pub fn segment(&mut self, image: &RgbImage, params: &DecodeParams) -> Result<Segmentation, ModelError> {
        let fail = |reason: String| ModelError {
            path: self.path.clone(),
            reason,
        };
        let letterbox = self.letterbox_for((image.width(), image.height()));
        let (w, h) = (letterbox.input.0 as usize, letterbox.input.1 as usize);
        let input =
            Tensor::from_array(([1, 3, h, w], letterbox.tensor(image))).map_err(|e| fail(e.to_string()))?;
        let input_name = self.info.input_name.clone();
        let outputs = self
            .session
            .run(ort::inputs![input_name.as_str() => input])
            .map_err(|e| fail(e.to_string()))?;
        let output = |name: &str| -> Result<(Vec<usize>, &[f32]), String> {
            let value = outputs
                .get(name)
                .ok_or_else(|| format!("the run gave no {name}"))?;
            let (shape, data) = value
                .try_extract_tensor::<f32>()
                .map_err(|e| format!("{name}: {e}"))?;
            Ok((shape.iter().map(|d| *d as usize).collect(), data))
        };
        let (shape0, data0) = output("output0").map_err(fail)?;
        let (shape1, data1) = output("output1").map_err(fail)?;
        let layout = OutputLayout::from_shapes(&shape0, &shape1).map_err(|e| fail(e.to_string()))?;
        if layout.classes != self.info.names.len() {
            return Err(fail(format!(
                "output0 has {} classes but the metadata names {}",
                layout.classes,
                self.info.names.len()
            )));
        }
        decode(data0, data1, layout, &letterbox, params).map_err(|e| fail(e.to_string()))
    }
}

/// The input of a dynamic model for a frame, as Ultralytics' rectangular inference makes
/// it: scaled to fit `imgsz`, each side padded up to the next multiple of `stride`.
pub fn dynamic_input(source: (u32, u32), imgsz: (u32, u32), stride: u32) -> (u32, u32) {
    let scale = (f64::from(imgsz.0) / f64::from(source.0)).min(f64::from(imgsz.1) / f64::from(source.1));
    let side = |s: u32, limit: u32| {
        let scaled = ((f64::from(s) * scale).round() as u32).clamp(1, limit);
        scaled + (limit - scaled) % stride
    };
    (side(source.0, imgsz.0), side(source.1, imgsz.1))
}

/// Reads and checks the metadata and the interface.
fn inspect(session: &Session) -> Result<ModelInfo, String> {
    let metadata = session.metadata().map_err(|e| format!("metadata: {e}"))?;
    if let Some(task) = metadata.custom("task")
        && task != "segment"
    {
        return Err(format!(
            "its task is {task:?}; seamap needs a segmentation model (a YOLO …-seg export, task \"segment\")"
        ));
    }
    let names = parse_names(&metadata.custom("names").ok_or("its metadata has no `names`")?)?;
    let imgsz = metadata
        .custom("imgsz")
        .map_or(Ok((640, 640)), |t| parse_imgsz(&t))?;
    let stride = metadata.custom("stride").map_or(Ok(32), |t| {
        t.trim()
            .parse::<u32>()
            .ok()
            .filter(|s| *s > 0)
            .ok_or(format!("metadata `stride` is {t:?}, not a positive integer"))
    })?;
    drop(metadata);

    let [input] = session.inputs() else {
        return Err(format!(
            "it has {} inputs; expected one, images [1, 3, H, W]",
            session.inputs().len()
        ));
    };
    let dims = |value: &ValueType, what: &str, rank: usize| -> Result<Vec<i64>, String> {
        match value {
            ValueType::Tensor { ty, shape, .. }
                if *ty == ort::value::TensorElementType::Float32 && shape.len() == rank =>
            {
                Ok(shape.to_vec())
            }
            other => Err(format!(
                "{what} is {other:?}; expected a float32 tensor of rank {rank}"
            )),
        }
    };
    let shape = dims(input.dtype(), &format!("input {}", input.name()), 4)?;
    let fixed = |d: i64| (d > 0).then_some(d as u32);
    if shape[0] > 1 || shape[1] != 3 {
        return Err(format!(
            "input {} has shape {shape:?}; expected [1, 3, H, W]",
            input.name()
        ));
    }
    let fixed_input = match (fixed(shape[3]), fixed(shape[2])) {
        (Some(w), Some(h)) => Some((w, h)),
        (None, None) => None,
        _ => return Err(format!("input {} fixes one side only: {shape:?}", input.name())),
    };
    let output = |name: &str, rank: usize| -> Result<Vec<i64>, String> {
        let outlet = session
            .outputs()
            .iter()
            .find(|o| o.name() == name)
            .ok_or_else(|| {
                let names: Vec<&str> = session.outputs().iter().map(|o| o.name()).collect();
                format!("it has no output {name} (its outputs: {names:?}); expected output0 and output1")
            })?;
        dims(outlet.dtype(), &format!("output {name}"), rank)
    };
    let out0 = output("output0", 3)?;
    let out1 = output("output1", 4)?;
    let rows = 4 + names.len() + MASK_COEFFICIENTS;
    if out0[1] > 0 && out0[1] as usize != rows {
        return Err(format!(
            "output0 has shape {out0:?}: {} rows per anchor, expected 4 + {} classes + 32 = {rows}",
            out0[1],
            names.len()
        ));
    }
    if out1[1] > 0 && out1[1] as usize != MASK_COEFFICIENTS {
        return Err(format!("output1 has shape {out1:?}: expected 32 prototypes"));
    }
    Ok(ModelInfo {
        names,
        imgsz,
        stride,
        fixed_input,
        input_name: input.name().to_owned(),
    })
}

/// Class names from Ultralytics' `names`, a Python dict literal such as
/// `{0: 'piling', 1: 'disk'}`; the indices must run 0, 1, 2, …
pub fn parse_names(text: &str) -> Result<Vec<String>, String> {
    let bad = || format!("metadata `names` is {text:?}, not a dict of class indices to names");
    let body = text
        .trim()
        .strip_prefix('{')
        .and_then(|t| t.strip_suffix('}'))
        .ok_or_else(bad)?;
    let mut names = Vec::new();
    let mut rest = body.trim();
    while !rest.is_empty() {
        let (index, after) = rest.split_once(':').ok_or_else(bad)?;
        let index: usize = index.trim().parse().map_err(|_| bad())?;
        let after = after.trim_start();
        let quote = after
            .chars()
            .next()
            .filter(|c| *c == '\'' || *c == '"')
            .ok_or_else(bad)?;
        let end = after[1..].find(quote).ok_or_else(bad)? + 1;
        if index != names.len() {
            return Err(format!(
                "metadata `names` skips from {} to class {index}",
                names.len()
            ));
        }
        names.push(after[1..end].to_owned());
        rest = after[end + 1..].trim_start();
        rest = rest.strip_prefix(',').unwrap_or(rest).trim_start();
    }
    if names.is_empty() {
        return Err(bad());
    }
    Ok(names)
}

/// `(width, height)` from Ultralytics' `imgsz`: `[h, w]` or one number.
pub fn parse_imgsz(text: &str) -> Result<(u32, u32), String> {
    let bad = || format!("metadata `imgsz` is {text:?}, not [height, width] or a size");
    let numbers: Vec<u32> = text
        .trim()
        .trim_start_matches('[')
        .trim_end_matches(']')
        .split(',')
        .map(|v| v.trim().parse().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    match numbers.as_slice() {
        [s] if *s > 0 => Ok((*s, *s)),
        [h, w] if *h > 0 && *w > 0 => Ok((*w, *h)),
        _ => Err(bad()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ultralytics_metadata_parses_and_bad_values_are_named() {
        assert_eq!(
            parse_names("{0: 'piling', 1: \"disk\"}").unwrap(),
            ["piling", "disk"]
        );
        assert_eq!(parse_names("{0: 'a, b'}").unwrap(), ["a, b"]);
        assert!(parse_names("{1: 'x'}").unwrap_err().contains("skips"));
        assert!(parse_names("['x']").unwrap_err().contains("not a dict"));
        assert_eq!(parse_imgsz("[480, 640]").unwrap(), (640, 480));
        assert_eq!(parse_imgsz("320").unwrap(), (320, 320));
        assert!(parse_imgsz("[0, 640]").is_err());
    }

    #[test]
    fn dynamic_inputs_are_padded_to_the_stride_like_ultralytics() {
        assert_eq!(dynamic_input((960, 540), (640, 640), 32), (640, 384));
        assert_eq!(dynamic_input((480, 640), (640, 640), 32), (480, 640));
        assert_eq!(dynamic_input((640, 640), (640, 640), 32), (640, 640));
    }
}
