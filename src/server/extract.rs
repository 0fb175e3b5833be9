//! Reading requests: a JSON extractor whose every rejection is a problem naming the field, and
//! the `GET /v1/envmap` query mapped onto the core's [`EnvmapRequest`].

use super::error::ApiError;
use crate::atmosphere::AtmosphereSpec;
use crate::bake::encode::{ExrCompression, Format};
use crate::bake::request::EnvmapRequest;
use crate::lut::Quality;
use crate::render::request::{Angles, Observer};
use crate::render::units::Units;
use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::{HeaderMap, StatusCode, header};
use serde::de::DeserializeOwned;
use std::fmt::Write as _;

/// A JSON body deserialised with the path of the failing field kept (`sun.zenith_deg: invalid
/// type: string "abc", expected f64`), unlike axum's `Json`, whose rejection is plain text.
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        if !is_json(req.headers()) {
            return Err(ApiError::UnsupportedMediaType {
                detail: "the body must be JSON, sent with Content-Type: application/json".into(),
            });
        }
        let bytes = Bytes::from_request(req, state).await.map_err(|e| {
            if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::TooLarge {
                    field: None,
                    detail: format!("body: {}", e.body_text()),
                }
            } else {
                ApiError::Malformed {
                    detail: format!("body: {}", e.body_text()),
                }
            }
        })?;
        parse_json(&bytes).map(ApiJson)
    }
}

/// `application/json` or any `+json` type, parameters (`; charset=utf-8`) allowed.
fn is_json(headers: &HeaderMap) -> bool {
    let Some(ct) = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
    else {
        return false;
    };
    let essence = ct
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    essence == "application/json"
        || (essence.starts_with("application/") && essence.ends_with("+json"))
}

/// Deserialises `bytes`, turning serde's error into a problem that names the field.
///
/// A syntax error is 400; everything else is 422 — including a number too large for an f64
/// (`1e999`), which is valid JSON (RFC 8259 sets no range) but not a finite number.
///
/// The body is read into a JSON value first and held to the schema's reading of JSON before
/// the request type sees it: `null` is no value of any field (leave a field out for its
/// default), and a number with an integral value is an integer whichever way it is written
/// (`27.0` is JSON Schema's integer 27, which serde would refuse for an integer field).
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    // Every request body is a JSON object; serde would also read a struct from an array
    // (`[]` as every field left out). A body that is not JSON at all stays a syntax error.
    if bytes.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{')
        && serde_json::from_slice::<serde::de::IgnoredAny>(bytes).is_ok()
    {
        return Err(ApiError::invalid("body", "must be a JSON object"));
    }
    // Most bodies hold no `null` and no integer spelled as a float: serde's direct reading
    // then gives the same value at a fifth of the cost. Anything else (a `null` token, or a
    // body serde refuses) is read through the value below, which has the last word.
    if !contains(bytes, b"null")
        && let Ok(v) = serde_json::from_slice::<T>(bytes)
    {
        return Ok(v);
    }
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let mut value: serde_json::Value =
        serde_path_to_error::deserialize(&mut *de).map_err(problem_at)?;
    de.end().map_err(|e| json_problem(".", &e))?;
    let mut path = String::new();
    schema_reading(&mut value, &mut path)?;
    serde_path_to_error::deserialize(value).map_err(problem_at)
}

fn problem_at(e: serde_path_to_error::Error<serde_json::Error>) -> ApiError {
    // serde_path_to_error writes `?` for a segment it could not name (mid-syntax error).
    let path = e
        .path()
        .to_string()
        .split('.')
        .filter(|s| *s != "?")
        .collect::<Vec<_>>()
        .join(".");
    json_problem(&path, &e.into_inner())
}

/// Whether `needle` occurs in `haystack` (inside a string too: a false alarm costs only the
/// slower reading).
fn contains(haystack: &[u8], needle: &[u8]) -> bool {
    memchr::memmem::find(haystack, needle).is_some()
}

/// Refuses `null` anywhere (naming its path) and writes integral numbers as integers.
fn schema_reading(value: &mut serde_json::Value, path: &mut String) -> Result<(), ApiError> {
    use serde_json::Value;
    match value {
        Value::Null => {
            let field = if path.is_empty() {
                "body".to_string()
            } else {
                path.clone()
            };
            Err(ApiError::invalid(
                field,
                "null is not a value here; leave the field out for its default",
            ))
        }
        Value::Number(n) => {
            if let Some(i) = integral(n) {
                *n = i;
            }
            Ok(())
        }
        Value::Array(items) => {
            let len = path.len();
            for (i, item) in items.iter_mut().enumerate() {
                // Writing into a String cannot fail.
                let _ = write!(path, "[{i}]");
                schema_reading(item, path)?;
                path.truncate(len);
            }
            Ok(())
        }
        Value::Object(map) => {
            let len = path.len();
            for (key, item) in map.iter_mut() {
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(key);
                schema_reading(item, path)?;
                path.truncate(len);
            }
            Ok(())
        }
        Value::Bool(_) | Value::String(_) => Ok(()),
    }
}

/// `n` as an integer when it is a float with an integral value that an f64 holds exactly
/// (|n| ≤ 2⁵³); −0.0 stays a float so that its sign survives.
fn integral(n: &serde_json::Number) -> Option<serde_json::Number> {
    const EXACT: f64 = 9_007_199_254_740_992.0; // 2^53
    if n.is_i64() || n.is_u64() {
        return None;
    }
    let x = n.as_f64()?;
    if x.fract() != 0.0 || x.abs() > EXACT || (x == 0.0 && x.is_sign_negative()) {
        return None;
    }
    Some(if x < 0.0 {
        serde_json::Number::from(x as i64)
    } else {
        serde_json::Number::from(x as u64)
    })
}

fn json_problem(path: &str, e: &serde_json::Error) -> ApiError {
    use serde_json::error::Category;
    let message = e.to_string();
    // A field inside a flattened struct has no path of its own; its message starts with it.
    let field = (path != "." && !path.is_empty())
        .then(|| path.to_string())
        .or_else(|| leading_field(&message));
    // The core's own deserialisers already prefix their messages with the field.
    let detail = match &field {
        Some(f) if !message.starts_with(f.as_str()) => format!("{f}: {message}"),
        _ => message.clone(),
    };
    if message.starts_with("number out of range") {
        let f = field.clone().unwrap_or_else(|| "body".into());
        return ApiError::Invalid {
            detail: format!("{f}: must be a finite number ({message})"),
            field: Some(f),
        };
    }
    match e.classify() {
        Category::Syntax | Category::Eof | Category::Io => ApiError::Malformed {
            detail: format!("malformed JSON: {detail}"),
        },
        Category::Data => ApiError::Invalid {
            field: field.or_else(|| backticked(&message)),
            detail,
        },
    }
}

/// The field a message starts with (`sun.zenith_deg: invalid type ...`), if it does.
fn leading_field(message: &str) -> Option<String> {
    let (head, _) = message.split_once(": ")?;
    let is_path = !head.is_empty()
        && head
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '[' | ']'));
    is_path.then(|| head.to_string())
}

/// The first name in backticks of a serde message (`missing field `views``), if any.
fn backticked(message: &str) -> Option<String> {
    let start = message.find('`')? + 1;
    let len = message[start..].find('`')?;
    Some(message[start..start + len].to_string())
}

/// The query parameters of `GET /v1/envmap`, in the order the documentation lists them.
pub const ENVMAP_QUERY: [&str; 22] = [
    "preset",
    "sun_zenith_deg",
    "sun_azimuth_deg",
    "altitude_m",
    "width",
    "format",
    "quality",
    "units",
    "exposure",
    "sun_disc",
    "max_orders",
    "tolerance",
    "layout",
    "face_size",
    "prefilter",
    "mips",
    "compression",
    "half",
    "latitude_deg",
    "longitude_deg",
    "time",
    "elevation_m",
];

/// Maps a field of the core's request onto the query parameter a client wrote.
pub fn query_field(core_field: &str) -> String {
    let renamed = [
        ("atmosphere.preset", "preset"),
        ("sun.zenith_deg", "sun_zenith_deg"),
        ("sun.azimuth_deg", "sun_azimuth_deg"),
        ("observer.altitude_m", "altitude_m"),
        ("sun.latitude_deg", "latitude_deg"),
        ("sun.longitude_deg", "longitude_deg"),
        ("sun.time", "time"),
        ("sun.elevation_m", "elevation_m"),
    ];
    for (core, query) in renamed {
        if core_field == core {
            return query.to_string();
        }
    }
    core_field.to_string()
}

/// The same error with its field named as in the query string.
pub fn in_query_terms(e: ApiError) -> ApiError {
    match e {
        ApiError::Invalid {
            field: Some(f),
            detail,
        } => {
            let q = query_field(&f);
            let detail = match detail.strip_prefix(f.as_str()) {
                Some(rest) => format!("{q}{rest}"),
                None => detail,
            };
            ApiError::Invalid {
                field: Some(q),
                detail,
            }
        }
        other => other,
    }
}

pub(super) fn number(name: &str, v: &str) -> Result<f64, ApiError> {
    v.trim()
        .parse::<f64>()
        .map_err(|_| ApiError::invalid(name, format!("must be a number, is \"{v}\"")))
}

pub(super) fn whole(name: &str, v: &str) -> Result<u64, ApiError> {
    v.trim()
        .parse::<u64>()
        .map_err(|_| ApiError::invalid(name, format!("must be a whole number ≥ 0, is \"{v}\"")))
}

pub(super) fn boolean(name: &str, v: &str) -> Result<bool, ApiError> {
    match v.trim() {
        "true" | "1" => Ok(true),
        "false" | "0" => Ok(false),
        _ => Err(ApiError::invalid(
            name,
            format!("must be true or false, is \"{v}\""),
        )),
    }
}

/// Refuses a query parameter not in `known`, or one given twice; else a lookup of a value by
/// its name.
pub(super) fn known_pairs<'q>(
    pairs: &'q [(String, String)],
    known: &[&str],
) -> Result<impl Fn(&str) -> Option<&'q str>, ApiError> {
    let mut seen: Vec<&str> = Vec::new();
    for (k, _) in pairs {
        if !known.contains(&k.as_str()) {
            return Err(ApiError::invalid(
                k.as_str(),
                format!("unknown query parameter; known: {}", known.join(", ")),
            ));
        }
        if seen.contains(&k.as_str()) {
            return Err(ApiError::invalid(k.as_str(), "given more than once"));
        }
        seen.push(k);
    }
    Ok(move |name: &str| {
        pairs
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    })
}

/// Turns the query pairs of `GET /v1/envmap` into the request `POST /v1/envmap` takes: every
/// parameter is optional except `sun_zenith_deg`; unknown or repeated parameters are refused.
pub fn envmap_query(pairs: &[(String, String)]) -> Result<EnvmapRequest, ApiError> {
    let get = known_pairs(pairs, &ENVMAP_QUERY)?;
    let place = super::lighting::sun_place_query(&get)?;
    let zenith = match (get("sun_zenith_deg"), &place) {
        (Some(v), None) => number("sun_zenith_deg", v)?,
        (None, Some(_)) => 0.0,
        (Some(_), Some(_)) => {
            return Err(ApiError::invalid(
                "sun_zenith_deg",
                "give the sun's angles or latitude_deg, longitude_deg and time, not both",
            ));
        }
        (None, None) => {
            return Err(ApiError::invalid(
                "sun_zenith_deg",
                "is required (or latitude_deg, longitude_deg and time)",
            ));
        }
    };
    let azimuth = get("sun_azimuth_deg")
        .map(|v| number("sun_azimuth_deg", v))
        .transpose()?
        .unwrap_or(0.0);
    let altitude = get("altitude_m")
        .map(|v| number("altitude_m", v))
        .transpose()?
        .unwrap_or(0.0);
    let width = get("width").map(|v| whole("width", v)).transpose()?;
    let format = match get("format") {
        None => None,
        Some(v) => Some(Format::parse(v.trim()).ok_or_else(|| {
            ApiError::invalid("format", format!("must be exr, hdr or png, is \"{v}\""))
        })?),
    };
    let quality = match get("quality") {
        None => Quality::default(),
        Some(v) => Quality::parse(v.trim()).ok_or_else(|| {
            ApiError::invalid(
                "quality",
                format!("must be draft, balanced or high, is \"{v}\""),
            )
        })?,
    };
    let units = match get("units") {
        None => None,
        Some(v) => Some(Units::parse(v.trim()).ok_or_else(|| {
            ApiError::invalid(
                "units",
                format!("must be radiance or luminance, is \"{v}\""),
            )
        })?),
    };
    let exposure = get("exposure").map(|v| number("exposure", v)).transpose()?;
    let sun_disc = get("sun_disc")
        .map(|v| boolean("sun_disc", v))
        .transpose()?
        .unwrap_or(false);
    let max_orders = match get("max_orders") {
        None => None,
        Some(v) => {
            let n = whole("max_orders", v)?;
            Some(u32::try_from(n).map_err(|_| {
                ApiError::invalid("max_orders", format!("must be in [1, 256], is {n}"))
            })?)
        }
    };
    let tolerance = get("tolerance")
        .map(|v| number("tolerance", v))
        .transpose()?;
    // Start from the JSON request's defaults so GET and POST cannot drift apart.
    let atmosphere = match get("preset") {
        Some(name) => AtmosphereSpec::Preset {
            preset: name.to_string(),
        },
        None => AtmosphereSpec::default(),
    };
    let sun = Angles {
        zenith_deg: zenith,
        azimuth_deg: azimuth,
    };
    let mut req = EnvmapRequest::new(atmosphere, sun);
    req.scene.medium.observer = Observer {
        altitude_m: altitude,
    };
    req.scene.medium.quality = quality;
    req.scene.max_orders = max_orders;
    req.scene.tolerance = tolerance;
    if let Some(w) = width {
        req.width = w;
    }
    if let Some(f) = format {
        req.format = f;
    }
    if let Some(u) = units {
        req.units = u;
    }
    req.exposure = exposure;
    req.sun_disc = sun_disc;
    req.compression = match get("compression") {
        None => None,
        Some(v) => Some(ExrCompression::parse(v.trim()).ok_or_else(|| {
            ApiError::invalid(
                "compression",
                format!("must be none, zip or piz, is \"{v}\""),
            )
        })?),
    };
    req.half = get("half").map(|v| boolean("half", v)).transpose()?;
    if let Some(p) = place {
        req.scene.sun = crate::render::request::SunSpec::Place(p);
    }
    super::lighting::layout_query(&get, &mut req)?;
    Ok(req)
}
