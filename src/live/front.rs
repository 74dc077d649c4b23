//! The live view's front door: the port viewers connect to, passing each connection through
//! to the Foxglove server behind it on loopback. The server (`foxglove` 0.30) negotiates
//! `foxglove.sdk.v1` and `foxglove.sdk.v1.1` only and refuses a client that offers neither
//! with HTTP 400; viewers of the ws-protocol generation (`@foxglove/ws-protocol`, older
//! Foxglove and Lichtblick releases) offer only `foxglove.websocket.v1`, the same protocol
//! under its older name. For such a client the front offers the server `foxglove.sdk.v1`
//! and answers the client in its own name; every other byte passes through unchanged.

use std::net::SocketAddr;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

/// The subprotocol name of ws-protocol clients.
pub const WEBSOCKET_V1: &str = "foxglove.websocket.v1";
/// The name the server knows that protocol by.
const SDK_V1: &str = "foxglove.sdk.v1";
/// An HTTP request or response head longer than this is not a WebSocket handshake.
const MAX_HEAD_BYTES: usize = 16 << 10;
/// A connection that has not sent its handshake by then is closed.
const HEAD_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Accepts viewers on `listener` for ever, each passed through to `server`.
pub async fn serve(listener: TcpListener, server: SocketAddr) {
    loop {
        match listener.accept().await {
            Ok((client, peer)) => {
                tokio::spawn(async move {
                    if let Err(e) = pass_through(client, server).await {
                        tracing::debug!(%peer, error = %e, "live view connection ended");
                    }
                });
            }
            Err(e) => {
                // out of file descriptors and the like: wait rather than spin
                tracing::warn!(error = %e, "live view: cannot accept a connection");
                tokio::time::sleep(std::time::Duration::from_millis(100)).await;
            }
        }
    }
}

async fn pass_through(mut client: TcpStream, server: SocketAddr) -> std::io::Result<()> {
    client.set_nodelay(true)?;
    let (request, early) = tokio::time::timeout(HEAD_TIMEOUT, read_head(&mut client))
        .await
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::TimedOut, "no handshake"))??;
    let (request, renamed) = offer_sdk_name(&request);
    let mut upstream = TcpStream::connect(server).await?;
    upstream.set_nodelay(true)?;
    upstream.write_all(&request).await?;
    upstream.write_all(&early).await?;
    let (response, early) = read_head(&mut upstream).await?;
    let response = match renamed {
        true => answer_in_old_name(&response),
        false => response,
    };
    client.write_all(&response).await?;
    client.write_all(&early).await?;
    tokio::io::copy_bidirectional(&mut client, &mut upstream).await?;
    Ok(())
}

/// Reads an HTTP head (through its blank line) and what came after it in the same reads.
async fn read_head(stream: &mut TcpStream) -> std::io::Result<(Vec<u8>, Vec<u8>)> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let rest = buf.split_off(end + 4);
            return Ok((buf, rest));
        }
        if buf.len() > MAX_HEAD_BYTES {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                "HTTP head too long",
            ));
        }
        let n = stream.read(&mut chunk).await?;
        if n == 0 {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// The request head with `foxglove.websocket.v1` offered as `foxglove.sdk.v1`, when the
/// client offers no `foxglove.sdk.*` name of its own; and whether it was renamed.
pub fn offer_sdk_name(head: &[u8]) -> (Vec<u8>, bool) {
    rewrite_protocol(head, |tokens| {
        let old = tokens.contains(&WEBSOCKET_V1);
        let new = tokens.iter().any(|t| t.starts_with("foxglove.sdk."));
        (old && !new).then(|| {
            tokens
                .iter()
                .map(|t| if *t == WEBSOCKET_V1 { SDK_V1 } else { t })
                .collect::<Vec<_>>()
                .join(", ")
        })
    })
}

/// The response head with the server's `foxglove.sdk.v1` answered as `foxglove.websocket.v1`.
pub fn answer_in_old_name(head: &[u8]) -> Vec<u8> {
    rewrite_protocol(head, |tokens| {
        (tokens == [SDK_V1]).then(|| WEBSOCKET_V1.to_string())
    })
    .0
}

/// `head` with the value of its `Sec-WebSocket-Protocol` header lines replaced by what
/// `rename` makes of their comma-separated tokens (`None`: left as it is); and whether any
/// was replaced.
fn rewrite_protocol(head: &[u8], rename: impl Fn(&[&str]) -> Option<String>) -> (Vec<u8>, bool) {
    let Ok(text) = std::str::from_utf8(head) else {
        return (head.to_vec(), false);
    };
    let mut out = String::with_capacity(text.len() + 8);
    let mut renamed = false;
    for line in text.split_inclusive("\r\n") {
        let replaced = line.split_once(':').and_then(|(name, value)| {
            if !name.trim().eq_ignore_ascii_case("sec-websocket-protocol") {
                return None;
            }
            let tokens: Vec<&str> = value.trim().split(',').map(str::trim).collect();
            rename(&tokens).map(|v| format!("{name}: {v}\r\n"))
        });
        match replaced {
            Some(l) => {
                out += &l;
                renamed = true;
            }
            None => out += line,
        }
    }
    (out.into_bytes(), renamed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_client_without_an_sdk_name_is_renamed() {
        let head =
            |p: &str| format!("GET / HTTP/1.1\r\nHost: x\r\nsec-websocket-protocol: {p}\r\n\r\n");
        let (h, r) = offer_sdk_name(head("foxglove.websocket.v1").as_bytes());
        assert!(r);
        assert_eq!(String::from_utf8(h).unwrap(), head("foxglove.sdk.v1"));
        for p in [
            "foxglove.sdk.v1",
            "foxglove.websocket.v1, foxglove.sdk.v1.1",
            "other",
        ] {
            let (h, r) = offer_sdk_name(head(p).as_bytes());
            assert!(!r, "{p}");
            assert_eq!(h, head(p).as_bytes());
        }
        let answer =
            "HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n";
        assert_eq!(
            String::from_utf8(answer_in_old_name(answer.as_bytes())).unwrap(),
            "HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n"
        );
    }
}
