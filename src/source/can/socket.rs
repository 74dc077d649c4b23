//! The SocketCAN socket under tokio (an `AsyncFd` around socketcan's `CanFdSocket`, which
//! receives classic and FD frames alike).

use super::CanFrame;
use socketcan::{CanAnyFrame, EmbeddedFrame, Frame, Socket};
use std::time::{SystemTime, UNIX_EPOCH};
use tokio::io::unix::AsyncFd;

#[derive(Debug, thiserror::Error)]
pub enum SocketError {
    #[error(
        "CAN interface '{interface}': not available here, no SocketCAN support or no such interface ({source}); replay a candump log instead"
    )]
    NoCan {
        interface: String,
        source: std::io::Error,
    },
    #[error("CAN interface '{interface}': {source}")]
    Io {
        interface: String,
        source: std::io::Error,
    },
}

impl SocketError {
    /// The kernel or the machine lacks CAN (skip, rather than fail, a test that needs it).
    pub fn is_unsupported(&self) -> bool {
        matches!(self, SocketError::NoCan { .. })
    }
}

/// A CAN socket read asynchronously.
pub struct CanReader {
    interface: String,
    fd: AsyncFd<socketcan::CanFdSocket>,
}

impl CanReader {
    /// Opens `interface` (needs a tokio runtime).
    pub fn open(interface: &str) -> Result<Self, SocketError> {
        let sock = socketcan::CanFdSocket::open(interface).map_err(|source| {
            let unsupported = matches!(
                source.raw_os_error(),
                Some(libc_errno::ENODEV | libc_errno::EAFNOSUPPORT | libc_errno::EPROTONOSUPPORT)
            );
            if unsupported {
                SocketError::NoCan {
                    interface: interface.into(),
                    source,
                }
            } else {
                SocketError::Io {
                    interface: interface.into(),
                    source,
                }
            }
        })?;
        Self::from_socket(sock, interface)
    }

    /// Wraps an open socket (a real one, or a fake made from a socket pair in tests).
    pub fn from_socket(sock: socketcan::CanFdSocket, interface: &str) -> Result<Self, SocketError> {
        let io = |source| SocketError::Io {
            interface: interface.into(),
            source,
        };
        sock.set_nonblocking(true).map_err(io)?;
        Ok(Self {
            interface: interface.into(),
            // SAFETY: the socket owns its file descriptor, and nothing replaces or closes
            // it while the AsyncFd holds it.
            fd: unsafe { AsyncFd::register(sock) }.map_err(|e| io(e.into()))?,
        })
    }

    /// The next data frame; remote and error frames are skipped.
    pub async fn next_frame(&mut self) -> Result<CanFrame, SocketError> {
        loop {
            let mut guard = self.fd.readable().await.map_err(|source| SocketError::Io {
                interface: self.interface.clone(),
                source,
            })?;
            match guard.try_io(|inner| inner.get_ref().read_frame()) {
                Ok(Ok(frame)) => {
                    let t_ns = SystemTime::now()
                        .duration_since(UNIX_EPOCH)
                        .map_or(0, |d| d.as_nanos() as u64);
                    let f = match frame {
                        CanAnyFrame::Normal(f) => CanFrame {
                            t_ns,
                            id: f.raw_id(),
                            extended: f.is_extended(),
                            fd: false,
                            data: f.data().to_vec(),
                        },
                        CanAnyFrame::Fd(f) => CanFrame {
                            t_ns,
                            id: f.raw_id(),
                            extended: f.is_extended(),
                            fd: true,
                            data: f.data().to_vec(),
                        },
                        CanAnyFrame::Remote(_) | CanAnyFrame::Error(_) => continue,
                    };
                    return Ok(f);
                }
                Ok(Err(source)) => {
                    return Err(SocketError::Io {
                        interface: self.interface.clone(),
                        source,
                    });
                }
                Err(_would_block) => continue,
            }
        }
    }
}

/// errno values (Linux) that mean "no CAN here".
mod libc_errno {
    pub const ENODEV: i32 = 19;
    pub const EAFNOSUPPORT: i32 = 97;
    pub const EPROTONOSUPPORT: i32 = 93;
}
