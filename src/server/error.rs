//! One error type for every route, answered as RFC 9457 `application/problem+json`.
//!
//! Status codes (documented in `openapi.yaml`):
//!
//! | status | when |
//! |---|---|
//! | 400 | the body is not JSON at all (syntax error, truncated), or the query string cannot be read |
//! | 400 | also: a request with both `Content-Length` and `Transfer-Encoding` (a request-smuggling form) |
//! | 413 | the body is larger than the limit, the image asked for is wider than `--max-width`, or the work a request asks for is over the cost limit |
//! | 414 / 431 | the request line / the headers are longer than the server reads |
//! | 415 | a JSON body without `Content-Type: application/json` |
//! | 422 | well-formed, but a field is missing, unknown, of the wrong type, or breaks a rule |
//! | 404 / 405 | no such route / method |
//! | 503 | the work queue is full or the connection cap reached (`Retry-After` says when to try again, from the backlog), or the request took longer than `--request-timeout` |
//! | 500 | only a fault of the server itself (an encoder or a worker failing), never client input |

use crate::atmosphere::ValidationError;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

/// Seconds a client is asked to wait after a timeout.
pub const RETRY_AFTER_S: u64 = 1;

/// Everything a route can answer other than success.
#[derive(Debug, Clone, PartialEq)]
pub enum ApiError {
    /// The body or query could not be read at all (400).
    Malformed {
        detail: String,
    },
    /// A field is missing, unknown, of the wrong type, or breaks a rule (422).
    Invalid {
        field: Option<String>,
        detail: String,
    },
    /// The body or the image asked for is over a configured limit (413).
    TooLarge {
        field: Option<String>,
        detail: String,
    },
    /// A JSON route was sent something that does not say it is JSON (415).
    UnsupportedMediaType {
        detail: String,
    },
    NotFound {
        path: String,
    },
    MethodNotAllowed {
        method: String,
        path: String,
    },
    /// Every worker is busy and the wait queue is full, or the connection cap is reached (503
    /// with `Retry-After`: the seconds the backlog is expected to take).
    Busy {
        detail: String,
        retry_after_s: u64,
    },
    /// The request line is longer than the server reads (414).
    UriTooLong,
    /// The request's headers are larger than the server reads (431).
    HeadersTooLarge,
    /// The request took longer than `--request-timeout` (503 with `Retry-After`: a build it
    /// started goes on, so a retry may find the set ready).
    Timeout {
        after: std::time::Duration,
    },
    /// A fault of the server (500); never caused by what a client sent.
    Internal {
        detail: String,
    },
}

impl ApiError {
    pub fn invalid(field: impl Into<String>, rule: impl std::fmt::Display) -> ApiError {
        let field = field.into();
        ApiError::Invalid {
            detail: format!("{field}: {rule}"),
            field: Some(field),
        }
    }

    pub fn internal(detail: impl Into<String>) -> ApiError {
        ApiError::Internal {
            detail: detail.into(),
        }
    }

    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::Malformed { .. } => StatusCode::BAD_REQUEST,
            ApiError::Invalid { .. } => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::TooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType { .. } => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::NotFound { .. } => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed { .. } => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Busy { .. } | ApiError::Timeout { .. } => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::UriTooLong => StatusCode::URI_TOO_LONG,
            ApiError::HeadersTooLarge => StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
            ApiError::Internal { .. } => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The problem's `type` (a URN: stable, and resolvable by reading `openapi.yaml`) and `title`.
    fn kind(&self) -> (&'static str, &'static str) {
        match self {
            ApiError::Malformed { .. } => ("urn:skyserve:problem:malformed", "Malformed request"),
            ApiError::Invalid { .. } => ("urn:skyserve:problem:invalid", "Invalid request"),
            ApiError::TooLarge { .. } => ("urn:skyserve:problem:too-large", "Request too large"),
            ApiError::UnsupportedMediaType { .. } => (
                "urn:skyserve:problem:unsupported-media-type",
                "Unsupported media type",
            ),
            ApiError::NotFound { .. } => ("urn:skyserve:problem:not-found", "Not found"),
            ApiError::MethodNotAllowed { .. } => (
                "urn:skyserve:problem:method-not-allowed",
                "Method not allowed",
            ),
            ApiError::Busy { .. } => ("urn:skyserve:problem:busy", "Service busy"),
            ApiError::UriTooLong => ("urn:skyserve:problem:uri-too-long", "URI too long"),
            ApiError::HeadersTooLarge => (
                "urn:skyserve:problem:headers-too-large",
                "Request headers too large",
            ),
            ApiError::Timeout { .. } => ("urn:skyserve:problem:timeout", "Request timed out"),
            ApiError::Internal { .. } => ("urn:skyserve:problem:internal", "Internal error"),
        }
    }

    pub fn detail(&self) -> String {
        match self {
            ApiError::Malformed { detail }
            | ApiError::Invalid { detail, .. }
            | ApiError::TooLarge { detail, .. }
            | ApiError::UnsupportedMediaType { detail }
            | ApiError::Busy { detail, .. }
            | ApiError::Internal { detail } => detail.clone(),
            ApiError::UriTooLong => {
                "the request line is longer than the server reads; send the scene as a POST body"
                    .into()
            }
            ApiError::HeadersTooLarge => {
                "the request's headers are larger than the server reads".into()
            }
            ApiError::NotFound { path } => format!("no route for {path}; see openapi.yaml"),
            ApiError::MethodNotAllowed { method, path } => {
                format!("{path} does not answer {method}; see openapi.yaml")
            }
            ApiError::Timeout { after } => format!(
                "the request took longer than the limit of {} s (--request-timeout)",
                after.as_secs_f64()
            ),
        }
    }

    fn field(&self) -> Option<&str> {
        match self {
            ApiError::Invalid { field, .. } | ApiError::TooLarge { field, .. } => field.as_deref(),
            _ => None,
        }
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}", self.status().as_u16(), self.detail())
    }
}

impl From<ValidationError> for ApiError {
    fn from(e: ValidationError) -> ApiError {
        ApiError::invalid(e.field, e.rule)
    }
}

/// The body of every error answer.
#[derive(Serialize)]
struct Problem<'a> {
    #[serde(rename = "type")]
    kind: &'a str,
    title: &'a str,
    status: u16,
    detail: String,
    /// The request field the problem is about, where there is one (`sun.zenith_deg`).
    #[serde(skip_serializing_if = "Option::is_none")]
    field: Option<&'a str>,
}

impl ApiError {
    /// The problem body, as JSON bytes.
    pub fn problem_json(&self) -> Vec<u8> {
        let (kind, title) = self.kind();
        let problem = Problem {
            kind,
            title,
            status: self.status().as_u16(),
            detail: self.detail(),
            field: self.field(),
        };
        // A struct of strings always serialises; the fallback keeps this path panic-free.
        serde_json::to_vec(&problem).unwrap_or_else(|_| b"{}".to_vec())
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        let body = self.problem_json();
        let mut response = (status, body).into_response();
        let headers = response.headers_mut();
        headers.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        match self {
            ApiError::Busy { retry_after_s, .. } => {
                headers.insert(header::RETRY_AFTER, HeaderValue::from(retry_after_s.max(1)));
            }
            ApiError::Timeout { .. } => {
                headers.insert(header::RETRY_AFTER, HeaderValue::from(RETRY_AFTER_S));
            }
            _ => {}
        }
        response
    }
}
