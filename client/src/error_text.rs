//! Errors as `seamap` prints them: the chain of causes on one line, a server's refusal
//! (a `tonic::Status`) by its message and its code's name rather than tonic's debugging
//! form.

/// `error` and its causes on one line, joined with `: ` as anyhow's `{:#}` joins them;
/// every `tonic::Status` in the chain is shown as its message with its code's short name,
/// `no session "nosuch" (not found)`, and a cause that only repeats a status's message
/// is left out.
pub fn error_text(error: &anyhow::Error) -> String {
    let mut parts = Vec::new();
    let mut status_message: Option<&str> = None;
    for cause in error.chain() {
        let text = cause.to_string();
        // A status made from a transport error carries that error's text as its message
        // and the error itself as its source: say it once.
        if status_message
            .take()
            .is_some_and(|message| message.contains(&text))
        {
            continue;
        }
        match cause.downcast_ref::<tonic::Status>() {
            Some(status) => {
                parts.push(status_text(status));
                status_message = Some(status.message());
            }
            None => parts.push(text),
        }
    }
    parts.join(": ")
}

/// A status as a person reads it: its message, then its code's short name where the name
/// adds something (not for `UNKNOWN`, which says nothing); the code's description when
/// the message is empty.
pub fn status_text(status: &tonic::Status) -> String {
    let message = status.message().trim();
    match (message.is_empty(), code_name(status.code())) {
        (true, _) => status.code().description().to_owned(),
        (false, Some(name)) => format!("{message} ({name})"),
        (false, None) => message.to_owned(),
    }
}

/// A gRPC code's name in lower case, `NOT_FOUND` as `not found`; `None` for `OK` and
/// `UNKNOWN`.
fn code_name(code: tonic::Code) -> Option<&'static str> {
    use tonic::Code;
    Some(match code {
        Code::Ok | Code::Unknown => return None,
        Code::Cancelled => "cancelled",
        Code::InvalidArgument => "invalid argument",
        Code::DeadlineExceeded => "deadline exceeded",
        Code::NotFound => "not found",
        Code::AlreadyExists => "already exists",
        Code::PermissionDenied => "permission denied",
        Code::ResourceExhausted => "resource exhausted",
        Code::FailedPrecondition => "failed precondition",
        Code::Aborted => "aborted",
        Code::OutOfRange => "out of range",
        Code::Unimplemented => "unimplemented",
        Code::Internal => "internal",
        Code::Unavailable => "unavailable",
        Code::DataLoss => "data loss",
        Code::Unauthenticated => "unauthenticated",
    })
}
