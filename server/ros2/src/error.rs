//! The one error of a ROS 2 message seamap could not take.

use thiserror::Error;

use crate::cdr::CdrError;

/// A message refused: on which topic, of which type, which field, and why.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("topic {topic} ({type_name}): {}", describe(.field, .problem))]
pub struct Ros2Error {
    /// The topic, e.g. `/rov1/sonar_h/image`.
    pub topic: String,
    /// Its type, `package/msg/Name`.
    pub type_name: String,
    /// The field (a path such as `image.dtype`); empty when the message as a whole was
    /// refused (an unbound topic, an unsupported type).
    pub field: String,
    /// What was wrong.
    pub problem: String,
}

fn describe(field: &str, problem: &str) -> String {
    if field.is_empty() {
        problem.to_owned()
    } else {
        format!("field `{field}`: {problem}")
    }
}

impl Ros2Error {
    /// A field's error on a topic.
    pub fn in_field(topic: &str, type_name: &str, error: CdrError) -> Self {
        Self {
            topic: topic.to_owned(),
            type_name: type_name.to_owned(),
            field: error.field,
            problem: error.problem,
        }
    }

    /// A message refused as a whole.
    pub fn whole(topic: &str, type_name: &str, problem: impl std::fmt::Display) -> Self {
        Self {
            topic: topic.to_owned(),
            type_name: type_name.to_owned(),
            field: String::new(),
            problem: problem.to_string(),
        }
    }
}
