//! `tcpin` links: a TCP server whose clients are peers of their own, at most
//! `tcp_max_clients` at once. A connection beyond the cap is accepted and closed at once (its
//! descriptor given back before anything is read), so idle connections cannot take the
//! descriptors the stack needs for its own files (a parameter save, a log); the refusals are
//! logged at most once per [`LOG_INTERVAL`](super::log_limit::LOG_INTERVAL) with a count.

use super::link::{stream_peer, LinkEvent};
use super::log_limit::LogLimit;
use mavlink::dialects::common::MavMessage;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// What the accept loop logs, each kind rate-limited.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Line {
    OverCap,
    Refused,
    AcceptFailed,
}

/// Binds `addr` and serves its clients until the bridge is gone; returns the local address.
pub(super) async fn serve(
    addr: &str,
    events: mpsc::Sender<LinkEvent>,
    max_clients: usize,
) -> std::io::Result<SocketAddr> {
    let listener = tokio::net::TcpListener::bind(addr).await?;
    let local = listener.local_addr()?;
    tokio::spawn(accept_loop(listener, events, max_clients));
    Ok(local)
}

async fn accept_loop(
    listener: tokio::net::TcpListener,
    events: mpsc::Sender<LinkEvent>,
    max_clients: usize,
) {
    let clients = Arc::new(AtomicUsize::new(0));
    let mut log = LogLimit::default();
    loop {
        match listener.accept().await {
            Ok((stream, from)) => {
                if clients.load(Ordering::Relaxed) >= max_clients {
                    drop(stream);
                    if let Some(suppressed) = log.allow(&Line::OverCap, Instant::now()) {
                        tracing::warn!(%from, max_clients, suppressed, "TCP client refused: --tcp-max-clients reached, connection closed");
                    }
                } else {
                    connect(stream, from, &clients, &events, &mut log).await;
                }
            }
            Err(e) => {
                if let Some(suppressed) = log.allow(&Line::AcceptFailed, Instant::now()) {
                    tracing::warn!(error = %e, suppressed, "TCP accept failed");
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
        if events.is_closed() {
            break;
        }
    }
}

/// Makes an accepted stream a peer, counted in `clients` while it lives.
async fn connect(
    stream: tokio::net::TcpStream,
    from: SocketAddr,
    clients: &Arc<AtomicUsize>,
    events: &mpsc::Sender<LinkEvent>,
    log: &mut LogLimit<Line>,
) {
    let conn = async {
        let std = stream.into_std()?;
        let cfg = mavlink::TcpConfig::from_stream(std)?;
        mavlink::AsyncConnectable::connect_async::<MavMessage>(&cfg).await
    };
    match conn.await {
        Ok(c) => {
            tracing::info!(%from, "MAVLink TCP client connected");
            clients.fetch_add(1, Ordering::Relaxed);
            let clients = clients.clone();
            let events = events.clone();
            tokio::spawn(async move {
                stream_peer(Arc::new(c), format!("tcp client {from}"), false, events).await;
                clients.fetch_sub(1, Ordering::Relaxed);
            });
        }
        Err(e) => {
            if let Some(suppressed) = log.allow(&Line::Refused, Instant::now()) {
                tracing::warn!(%from, error = %e, suppressed, "TCP client refused");
            }
        }
    }
}
