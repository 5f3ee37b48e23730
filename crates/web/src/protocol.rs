//! The WebSocket protocol (docs/interface.md), version [`PROTOCOL_VERSION`]: JSON text
//! messages with a `type` field. Client messages are parsed strictly: unknown types, unknown
//! fields, wrong types, non-finite numbers and oversized messages are rejected with an
//! [`ErrorCode`] and never reach the controller.

use serde::{Deserialize, Serialize};
use tandem_control::Mode;

/// The protocol version; a `hello` with another version is refused.
pub const PROTOCOL_VERSION: u32 = 1;

/// The largest client message accepted (bytes); larger frames close the connection.
pub const MAX_MESSAGE_BYTES: usize = 4096;

/// The client message types of this version.
pub const CLIENT_TYPES: [&str; 7] =
    ["hello", "command", "head", "head_release", "calibration_point", "calibration_reset", "ping"];

/// A message from a page.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ClientMessage {
    /// The first message of every connection.
    Hello {
        /// Must be [`PROTOCOL_VERSION`].
        version: u32,
        /// The server's token (required for commands and the head stream on a non-loopback
        /// bind).
        #[serde(default)]
        token: Option<String>,
    },
    /// An operator choice from the menu: mode and/or pointing half-angle.
    Command {
        /// Echoed in the acknowledgement.
        id: u64,
        /// The mode to switch to.
        #[serde(default)]
        mode: Option<Mode>,
        /// `θ_d` (deg).
        #[serde(default)]
        theta_d_deg: Option<f64>,
    },
    /// The headset's viewer pose in its reference space (WebXR `local-floor`, y up, metres).
    Head {
        /// The XR frame's time (ms, the page's `performance.now()` clock).
        t_ms: f64,
        /// Viewer position.
        position: [f64; 3],
        /// Viewer orientation quaternion `[x, y, z, w]` (the viewer looks along its −z).
        orientation: [f64; 4],
    },
    /// The page stops streaming head poses (left immersive mode).
    HeadRelease,
    /// Calibration: the controller's tip (reference space) touches the robot's tool tip now.
    CalibrationPoint {
        /// Tip position in the reference space.
        position: [f64; 3],
    },
    /// Calibration: back to the session's default transform.
    CalibrationReset,
    /// Liveness check, answered with `pong`.
    Ping {
        /// Echoed.
        id: u64,
    },
}

impl ClientMessage {
    /// Whether the message acts on the controller (needs the token on a non-loopback bind).
    pub fn is_control(&self) -> bool {
        !matches!(self, ClientMessage::Hello { .. } | ClientMessage::Ping { .. })
    }

    fn check_finite(&self) -> bool {
        let fin = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match self {
            ClientMessage::Command { theta_d_deg, .. } => theta_d_deg.is_none_or(f64::is_finite),
            ClientMessage::Head { t_ms, position, orientation } => {
                t_ms.is_finite() && fin(position) && fin(orientation)
            }
            ClientMessage::CalibrationPoint { position } => fin(position),
            _ => true,
        }
    }
}

/// Why a message was refused (the `code` of an `error` message).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// Not JSON, not an object, missing or wrongly typed fields, unknown fields, non-finite
    /// numbers, binary frames.
    Malformed,
    /// A `type` this version does not know.
    UnknownType,
    /// Larger than [`MAX_MESSAGE_BYTES`].
    TooLarge,
    /// A `hello` with another version.
    UnsupportedVersion,
    /// Anything before the `hello`.
    HelloRequired,
    /// A control message without the token (view-only connection).
    Unauthorized,
    /// Over the connection's rate limit; the message was dropped.
    RateLimited,
    /// Well-formed but refused by the controller (e.g. `θ_d` out of range).
    Invalid,
    /// Another page streams the head pose.
    HeadOwned,
    /// The session did not apply the command in time.
    NotApplied,
}

/// A refusal: the code and a human-readable reason.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// The code.
    pub code: ErrorCode,
    /// Why.
    pub message: String,
}

impl Rejection {
    /// A rejection.
    pub fn new(code: ErrorCode, message: impl Into<String>) -> Rejection {
        Rejection { code, message: message.into() }
    }
}

/// Parses one text message.
pub fn parse(text: &str) -> Result<ClientMessage, Rejection> {
    if text.len() > MAX_MESSAGE_BYTES {
        return Err(Rejection::new(
            ErrorCode::TooLarge,
            format!("{} bytes; at most {MAX_MESSAGE_BYTES}", text.len()),
        ));
    }
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| Rejection::new(ErrorCode::Malformed, format!("not JSON: {e}")))?;
    let kind = value
        .get("type")
        .and_then(|t| t.as_str())
        .map(str::to_owned)
        .ok_or_else(|| Rejection::new(ErrorCode::Malformed, "no string field `type`"))?;
    if !CLIENT_TYPES.contains(&kind.as_str()) {
        return Err(Rejection::new(ErrorCode::UnknownType, format!("unknown type `{kind}`")));
    }
    let msg: ClientMessage = serde_json::from_value(value)
        .map_err(|e| Rejection::new(ErrorCode::Malformed, format!("`{kind}`: {e}")))?;
    if !msg.check_finite() {
        return Err(Rejection::new(ErrorCode::Malformed, format!("`{kind}`: non-finite number")));
    }
    Ok(msg)
}

/// The operator state every page shows and every acknowledgement carries.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Applied {
    /// The mode the operator chose (the mode in effect may be stop while the head is lost).
    pub mode: Mode,
    /// `θ_d` (deg).
    pub theta_d_deg: f64,
}

/// A message to a page (`state` snapshots are built by [`crate::state`]).
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage {
    /// The answer to `hello`.
    Welcome {
        /// [`PROTOCOL_VERSION`].
        version: u32,
        /// `"simulation"` or `"live"`.
        session: &'static str,
        /// Whether this connection may send control messages.
        can_control: bool,
        /// Whether the server requires a token (non-loopback bind).
        token_required: bool,
        /// The limits this connection is held to.
        limits: crate::limits::Limits,
    },
    /// A command was applied.
    Ack {
        /// The command's id.
        id: u64,
        /// The state after it.
        applied: Applied,
    },
    /// A refused message.
    Error {
        /// The refused command's id, when it had one.
        id: Option<u64>,
        /// Why.
        code: ErrorCode,
        /// Human-readable reason.
        message: String,
    },
    /// The answer to `ping`.
    Pong {
        /// The ping's id.
        id: u64,
    },
    /// A calibration point was taken.
    CalibrationAck {
        /// Points taken so far.
        points: usize,
        /// RMS residual of the fitted transform (m), once three points are in.
        rms_m: Option<f64>,
    },
}

impl ServerMessage {
    /// The JSON text.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| {
            format!(r#"{{"type":"error","id":null,"code":"invalid","message":"{e}"}}"#)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_client_type() {
        let cases = [
            (r#"{"type":"hello","version":1}"#, "hello"),
            (r#"{"type":"hello","version":1,"token":"ab"}"#, "hello"),
            (r#"{"type":"command","id":3,"mode":"circle"}"#, "command"),
            (r#"{"type":"command","id":4,"theta_d_deg":90}"#, "command"),
            (r#"{"type":"head","t_ms":1.5,"position":[0,1.6,0],"orientation":[0,0,0,1]}"#, "head"),
            (r#"{"type":"head_release"}"#, "head_release"),
            (r#"{"type":"calibration_point","position":[0,1,0]}"#, "calibration_point"),
            (r#"{"type":"calibration_reset"}"#, "calibration_reset"),
            (r#"{"type":"ping","id":9}"#, "ping"),
        ];
        for (text, kind) in cases {
            let m = parse(text).unwrap_or_else(|e| panic!("{text}: {e:?}"));
            assert_eq!(m.is_control(), !matches!(kind, "hello" | "ping"), "{text}");
        }
        assert_eq!(
            parse(r#"{"type":"command","id":3,"mode":"circle"}"#).unwrap(),
            ClientMessage::Command { id: 3, mode: Some(Mode::Circle), theta_d_deg: None }
        );
    }

    #[test]
    fn rejects_bad_messages_with_their_code() {
        let big = format!(r#"{{"type":"ping","id":1,"pad":"{}"}}"#, "x".repeat(MAX_MESSAGE_BYTES));
        let cases = [
            ("not json", ErrorCode::Malformed),
            ("[1,2]", ErrorCode::Malformed),
            (r#"{"id":1}"#, ErrorCode::Malformed),
            (r#"{"type":7}"#, ErrorCode::Malformed),
            (r#"{"type":"launch"}"#, ErrorCode::UnknownType),
            (r#"{"type":"command","id":1,"mode":"dance"}"#, ErrorCode::Malformed),
            (r#"{"type":"command","id":1,"extra":true}"#, ErrorCode::Malformed),
            (r#"{"type":"command","id":-1}"#, ErrorCode::Malformed),
            (
                r#"{"type":"head","t_ms":1,"position":[0,1],"orientation":[0,0,0,1]}"#,
                ErrorCode::Malformed,
            ),
            (
                r#"{"type":"head","t_ms":1e999,"position":[0,1,0],"orientation":[0,0,0,1]}"#,
                ErrorCode::Malformed,
            ),
            (r#"{"type":"ping"}"#, ErrorCode::Malformed),
            (big.as_str(), ErrorCode::TooLarge),
        ];
        for (text, code) in cases {
            let got = parse(text).expect_err(text);
            assert_eq!(got.code, code, "{text}: {}", got.message);
        }
    }

    proptest::proptest! {
        /// Any text, and any JSON object with a known type and arbitrary fields, is parsed or
        /// refused with a code: never a panic.
        #[test]
        fn parse_never_panics(text in ".{0,300}", kind in 0usize..CLIENT_TYPES.len(),
                              field in "[a-z_]{1,12}", value in proptest::prelude::any::<f64>()) {
            let _ = parse(&text);
            let obj = format!(r#"{{"type":"{}","{field}":{value}}}"#, CLIENT_TYPES[kind]);
            let _ = parse(&obj);
        }
    }

    #[test]
    fn server_messages_serialize_with_their_type() {
        let ack = ServerMessage::Ack {
            id: 2,
            applied: Applied { mode: Mode::Circle, theta_d_deg: 90.0 },
        };
        let v: serde_json::Value = serde_json::from_str(&ack.to_json()).unwrap();
        assert_eq!(v["type"], "ack");
        assert_eq!(v["applied"]["mode"], "circle");
        assert_eq!(v["applied"]["theta_d_deg"], 90.0);
        let err = ServerMessage::Error {
            id: None,
            code: ErrorCode::RateLimited,
            message: "slow down".into(),
        };
        let v: serde_json::Value = serde_json::from_str(&err.to_json()).unwrap();
        assert_eq!(v["code"], "rate_limited");
    }
}
