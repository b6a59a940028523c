//! Whether this page may command the bridge's arm, and why not: the token, who controls,
//! the protocol version. The e-stop goes out from every connected page.

use dragteach_protocol::{ClientMessage, ControlInfo, Hello, PROTOCOL_VERSION};

/// Why a request to the bridge was refused on this side (nothing was sent).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BridgeError {
    /// The socket is not open or the bridge has not said hello yet.
    #[error("not connected to a bridge")]
    NotConnected,
    /// This page has no valid token: it observes only.
    #[error("observing only: open the page with the bridge's token (&token=…) to command the arm")]
    NoToken,
    /// Another connection controls the arm.
    #[error("another client (#{0}) controls the arm")]
    OtherController(u64),
    /// The bridge speaks another protocol version: observe only.
    #[error("the bridge speaks protocol version {theirs}, this page {ours}: observing only")]
    Version {
        /// The bridge's version.
        theirs: u32,
        /// This page's version.
        ours: u32,
    },
    /// A message from the bridge that this page cannot read.
    #[error("unreadable message from the bridge: {0}")]
    Unreadable(String),
    /// A request this page refuses before sending it.
    #[error("{0}")]
    Invalid(String),
}

/// Whether a connection that said `hello` and was told `control` may command now.
pub fn may_command(
    connected: bool,
    hello: Option<&Hello>,
    control: Option<&ControlInfo>,
) -> Result<(), BridgeError> {
    let (Some(hello), Some(control)) = (hello, control) else {
        return Err(BridgeError::NotConnected);
    };
    if !connected {
        return Err(BridgeError::NotConnected);
    }
    if hello.protocol_version != PROTOCOL_VERSION {
        return Err(BridgeError::Version {
            theirs: hello.protocol_version,
            ours: PROTOCOL_VERSION,
        });
    }
    if !control.can_control {
        return Err(BridgeError::NoToken);
    }
    match control.controller {
        Some(id) if !control.you_control => Err(BridgeError::OtherController(id)),
        _ => Ok(()),
    }
}

/// Whether `message` may go out when commanding is `commanding`: like the stop button on any
/// pendant, every connected page may press the e-stop, and a page with the token may ask for
/// control while another controls. Asking for the bridge's recording commands nothing: any
/// connected page may.
pub fn may_send(
    message: &ClientMessage,
    commanding: Result<(), BridgeError>,
) -> Result<(), BridgeError> {
    match (message, commanding) {
        (_, Ok(())) => Ok(()),
        (ClientMessage::Estop {}, Err(BridgeError::OtherController(_) | BridgeError::NoToken)) => {
            Ok(())
        }
        (ClientMessage::RequestControl {}, Err(BridgeError::OtherController(_))) => Ok(()),
        (
            ClientMessage::GetRecording {},
            Err(
                BridgeError::OtherController(_)
                | BridgeError::NoToken
                | BridgeError::Version { .. },
            ),
        ) => Ok(()),
        (_, Err(e)) => Err(e),
    }
}
