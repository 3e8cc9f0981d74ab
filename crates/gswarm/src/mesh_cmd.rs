//! `gswarm node --config FILE`: one node of a distributed deployment on Zenoh. The file's
//! fields are `meshnode::Config`'s; the role runs in `meshnode`, over a `ZenohBus` and the
//! process's clock. This reads the files the configuration names and prints what the node
//! says as JSON lines on standard output (`mission`, `task`, `forwarded`, `report`, ...).

use anyhow::{anyhow, Result};
use meshnode::{Config, Files, Role, Running, Start};
use std::io::Write;
use std::path::Path;
use zenohlink::{Join, ZenohBus};

fn say(s: &meshnode::Said) {
    let mut o = std::io::stdout();
    // Standard output closed (the reader went away): the node goes on regardless.
    let _ = serde_json::to_writer(&mut o, s);
    let _ = writeln!(o);
    let _ = o.flush();
}

/// The keys, registry and delegation the configuration names, each file checked as the
/// other commands check it.
fn files(c: &Config) -> Result<Files> {
    Ok(Files {
        key: c.key.as_deref().map(crate::files::key).transpose()?,
        relay_key: c.relay_key.as_deref().map(crate::files::key).transpose()?,
        registry: c
            .registry
            .as_deref()
            .map(crate::files::registry)
            .transpose()?,
        delegation: c
            .delegation
            .as_deref()
            .map(|p| crate::files::read(p, crate::files::FileKind::Delegation))
            .transpose()?,
    })
}

pub fn run(path: &Path) -> Result<()> {
    let text = crate::files::read(path, crate::files::FileKind::NodeConfig)?;
    let c = Config::parse(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    if !c.on_loopback() {
        eprintln!(
            "gswarm node: endpoint {} is beyond this machine",
            c.endpoint
        );
    }
    if let (Some(db), None) = (&c.db, &c.checkpoints) {
        // A killed node's store loses every commit since its last WAL checkpoint to whoever
        // deletes its -wal file: only heads kept elsewhere would show it (docs/store.md).
        eprintln!(
            "gswarm node: {}: nothing beyond its files anchors this store (give `checkpoints = PATH` in {}, kept where the store's writer cannot write): a rollback would go unseen",
            db.display(),
            path.display()
        );
    }
    let join = if c.role == Role::Router {
        Join::Router {
            listen: c.endpoint.clone(),
            connect: c.router_connect.clone(),
        }
    } else {
        Join::Client {
            connect: c.endpoint.clone(),
        }
    };
    let clock = meshnode::Wall::start();
    let mut bus = ZenohBus::open(&join, 0).map_err(|e| anyhow!("{e}"))?;
    let net = scenario::coastal_net().map_err(|e| anyhow!("{e}"))?;
    let start = Start {
        config: &c,
        config_text: &text,
        files: files(&c)?,
        net: &net,
        default_epoch: scenario::EPOCH,
        id: 0,
    };
    let (mut role, said) =
        Running::start(start, &mut bus).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    said.iter().for_each(say);
    let mut tak = match (
        crate::tak_config(
            &c.tak,
            [&c.tak_ca, &c.tak_cert, &c.tak_key],
            crate::TAK_INTERVAL_MS,
            c.site
                .map(|s| crate::site_frame(&s))
                .transpose()
                .map_err(|why| anyhow!("{}: site: {why}", path.display()))?,
        )?,
        role.record(),
    ) {
        (Some(t), Some((_, _, epoch))) => Some(tak::Live::start(&t, &net, epoch)?),
        _ => None,
    };
    let mut after = |r: &Running| {
        if let (Some(t), Some((record, now, _))) = (tak.as_mut(), r.record()) {
            if let Some(Err(e)) = r.net_versions().map(|vs| t.follow(vs)) {
                eprintln!("the TAK picture reads by the net before the change: {e}");
            }
            t.publish(record, Vec::new(), now);
            if let Some(line) = t.notice() {
                eprintln!("{line}");
            }
        }
    };
    meshnode::run(&mut role, &mut bus, &clock, c.run_s, &mut say, &mut after)
        .map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// A sector node's record, rebuilt from its store (`gswarm explain --sector`).
pub fn sector_record(db: &Path) -> Result<(String, tbcspn::Record)> {
    crate::files::existing(db, crate::files::FileKind::Store)?;
    let net = scenario::coastal_net().map_err(|e| anyhow!("{e}"))?;
    meshnode::sector_record(db, &net, |c| {
        files(c).map_err(|e| meshnode::RoleError::Config(e.to_string()))
    })
    .map_err(|e| anyhow!("{}: {e}", db.display()))
}
