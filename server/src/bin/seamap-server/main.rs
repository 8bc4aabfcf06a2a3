//! `seamap-server`: the mapping service. Serves gRPC, HTTP and Zenoh over one set of
//! sessions; `--demo` adds a simulated vehicle. Prints one `<transport> listening on
//! <address>` line per transport on stdout once it is bound.

mod args;
mod config;
mod demo;

use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;
use clap::Parser;
use seamap_server::api::http::Readiness;
use seamap_server::api::tls::TlsConfig;
use seamap_server::api::zenoh::ZenohTransport;
use seamap_server::session::SessionRegistry;
use seamap_server::storage::DataDir;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tokio::task::JoinSet;
use tracing_subscriber::EnvFilter;

use args::Args;
use config::ServerConfig;

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            // The chain of causes on one line, never a backtrace (whatever RUST_BACKTRACE says).
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    if let Some(args::Command::Token(args::TokenCommand::Create { name, scopes })) = &args.command {
        return create_token(name, scopes);
    }
    let config = ServerConfig::resolve(&args)?;
    if args.print_config {
        print!("{}", toml::to_string(&config)?);
        return Ok(());
    }
    if args.check_config {
        println!("configuration is valid");
        return Ok(());
    }
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::new(&config.log))
        .with_writer(std::io::stderr)
        .init();
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?
        .block_on(serve(config, args))
}

/// `seamap-server token create`: the token once, and the entry the configuration keeps.
fn create_token(name: &str, scopes: &[String]) -> anyhow::Result<()> {
    let (token, digest) = seamap_server::auth::api_token::generate()?;
    let entry = seamap_server::auth::TokenSetting {
        name: name.to_owned(),
        sha3_256: digest,
        scopes: scopes.to_vec(),
    };
    // Checked as the server will check it.
    seamap_server::auth::AuthPolicy::new(&seamap_server::auth::AuthSettings {
        tokens: vec![entry.clone()],
        ..Default::default()
    })?;
    #[derive(serde::Serialize)]
    struct Entry {
        auth: Tokens,
    }
    #[derive(serde::Serialize)]
    struct Tokens {
        tokens: Vec<seamap_server::auth::TokenSetting>,
    }
    println!("token (shown once; give it to {name}): {token}");
    println!();
    println!("# add to the server's configuration:");
    print!(
        "{}",
        toml::to_string(&Entry {
            auth: Tokens { tokens: vec![entry] }
        })?
    );
    Ok(())
}

async fn serve(config: ServerConfig, args: Args) -> anyhow::Result<()> {
    let settings = config.service_settings();
    let auth = Arc::new(seamap_server::auth::AuthPolicy::new(&config.auth)?);
    if auth.is_on() {
        tracing::info!(
            tokens = config.auth.tokens.len(),
            "callers authenticated by token"
        );
    } else if config.auth.mode == Some(seamap_server::auth::AuthMode::None) {
        tracing::warn!(
            "authentication is off (auth.mode = \"none\" / --insecure): anyone who reaches a port may do anything"
        );
    }
    // Sessions that segment on the server need the runtime: say now whether they can.
    match seamap_segmentation::onnx_runtime::environment(&settings.onnx) {
        Ok(_) => tracing::info!("server-side segmentation available"),
        Err(error) if seamap_segmentation::onnx_runtime::library_path(&settings.onnx).is_some() => {
            tracing::warn!("{error}")
        }
        Err(error) => tracing::info!("{error}"),
    }
    let registry = if config.storage.ephemeral {
        tracing::info!("sessions are ephemeral: a restart loses them");
        SessionRegistry::new(settings)
    } else {
        let path = &config.storage.data_dir;
        let data_dir = DataDir::open(path)?;
        let (registry, report) = SessionRegistry::open(settings, data_dir, config.storage.settings.clone())
            .await
            .with_context(|| format!("recovering the sessions in {}", path.display()))?;
        tracing::info!(
            data_dir = %path.display(),
            sessions = report.sessions,
            replayed = report.replayed,
            unrecoverable = report.unrecoverable.len(),
            seconds = report.seconds,
            "sessions recovered"
        );
        registry
    };
    let registry = Arc::new(registry);
    let tls = match &config.tls {
        Some(settings) => {
            let load = |alpn: &[&[u8]]| TlsConfig::load(settings, alpn).context("tls");
            let configs = (load(&[b"h2"])?, load(&[b"h2", b"http/1.1"])?);
            tokio::spawn(reload_on_sighup(vec![configs.0.clone(), configs.1.clone()]));
            tracing::info!(cert = %settings.cert_file.display(), "gRPC and HTTP over TLS");
            Some(configs)
        }
        None => None,
    };
    let readiness = Arc::new(Readiness::default());
    let (stop, stopping) = watch::channel(false);
    let stopped = |mut rx: watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|stop| *stop).await;
    };
    let mut tasks: JoinSet<anyhow::Result<()>> = JoinSet::new();
    let mut grpc_address = None;
    if config.grpc.enabled {
        let listener = TcpListener::bind(config.grpc.listen)
            .await
            .with_context(|| format!("binding gRPC to {}", config.grpc.listen))?;
        let address = listener.local_addr()?;
        announce(format_args!("grpc listening on {address}"));
        grpc_address = Some(address);
        let serving = seamap_server::api::grpc::serve(
            listener,
            tls.as_ref().map(|t| t.0.clone()),
            config.limits.connections,
            Arc::clone(&registry),
            Arc::clone(&auth),
            config.ingest.max_item_bytes,
            stopped(stopping.clone()),
        );
        tasks.spawn(async move { serving.await.context("gRPC") });
    }
    if config.http.enabled {
        let listener = TcpListener::bind(config.http.listen)
            .await
            .with_context(|| format!("binding HTTP to {}", config.http.listen))?;
        announce(format_args!("http listening on {}", listener.local_addr()?));
        let serving = seamap_server::api::http::serve(
            listener,
            tls.as_ref().map(|t| t.1.clone()),
            config.limits.connections,
            Arc::clone(&registry),
            Arc::clone(&readiness),
            Arc::clone(&auth),
            stopped(stopping.clone()),
        );
        tasks.spawn(async move { serving.await.context("HTTP") });
    }
    if config.foxglove.enabled {
        let listener = TcpListener::bind(config.foxglove.listen)
            .await
            .with_context(|| format!("binding Foxglove to {}", config.foxglove.listen))?;
        announce(format_args!("foxglove listening on {}", listener.local_addr()?));
        let serving = seamap_server::api::foxglove::serve(
            listener,
            tls.as_ref().map(|t| t.1.clone()),
            config.limits.connections,
            Arc::clone(&registry),
            Arc::clone(&auth),
            stopped(stopping.clone()),
        );
        tasks.spawn(async move { serving.await.context("Foxglove") });
    }
    if config.zenoh.enabled {
        let zenoh = ZenohTransport::open(&config.zenoh_settings()).await?;
        for endpoint in &config.zenoh.settings.listen {
            announce(format_args!("zenoh listening on {endpoint}"));
        }
        let serving = zenoh.serve(
            Arc::clone(&registry),
            config.ingest.max_item_bytes,
            stopped(stopping.clone()),
        );
        tasks.spawn(async move { serving.await.context("Zenoh") });
    }
    readiness.set_ready();
    if args.demo {
        let grpc = grpc_address.context("--demo streams through gRPC, which is switched off")?;
        tokio::spawn(async move {
            if let Err(error) = demo::run(grpc, args.demo_scene).await {
                tracing::error!("demo vehicle: {error:#}");
            }
        });
    }
    tokio::select! {
        () = shutdown_signal() => tracing::info!("shutting down"),
        Some(result) = tasks.join_next() => {
            result??;
            anyhow::bail!("a transport stopped on its own");
        }
    }
    // A second signal exits at once: the log makes that as safe as a crash.
    tokio::spawn(async {
        shutdown_signal().await;
        tracing::warn!("second signal: exiting now");
        std::process::exit(130);
    });
    // Watches and ingest streams never end by themselves: end them (streams get their
    // final answer), then give the transports, and the snapshots of what the queues
    // held, a bounded time.
    registry.shut_down();
    let _ = stop.send(true);
    let grace = std::time::Duration::from_secs_f64(config.shutdown_grace_s);
    let drained = tokio::time::timeout(grace, async {
        while let Some(result) = tasks.join_next().await {
            result??;
        }
        registry.snapshot_all().await;
        anyhow::Ok(())
    })
    .await;
    match drained {
        Ok(result) => result,
        Err(_) => {
            tracing::warn!(
                grace_s = config.shutdown_grace_s,
                "transports still busy; exiting (the log keeps what was acknowledged)"
            );
            Ok(())
        }
    }
}

/// Reads the certificate and key again on every SIGHUP; a failed reload keeps the old ones.
async fn reload_on_sighup(configs: Vec<TlsConfig>) {
    #[cfg(unix)]
    {
        let Ok(mut hangup) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::hangup()) else {
            tracing::warn!("no SIGHUP handler: certificates are read at start only");
            return;
        };
        while hangup.recv().await.is_some() {
            match configs.iter().try_for_each(TlsConfig::reload) {
                Ok(()) => tracing::info!("SIGHUP: certificate and key read again"),
                Err(error) => tracing::error!(%error, "SIGHUP: keeping the old certificate"),
            }
        }
    }
    #[cfg(not(unix))]
    drop(configs);
}

/// Ctrl-C or SIGTERM (what `docker stop`, Kubernetes and systemd send).
async fn shutdown_signal() {
    let interrupt = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut terminate = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .expect("installing a SIGTERM handler");
        tokio::select! {
            _ = interrupt => {}
            _ = terminate.recv() => {}
        }
    }
    #[cfg(not(unix))]
    let _ = interrupt.await;
}

/// Prints where a transport listens (launchers and tests read it). A closed stdout is no
/// reason to stop serving, so a failed write is ignored.
fn announce(line: std::fmt::Arguments<'_>) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = out
        .write_fmt(line)
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush());
}
