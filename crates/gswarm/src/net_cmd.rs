//! `gswarm net propose | apply | space | diff`: changing a recorded node's net under governance.
//! The checks are `node::Node::change_net`'s; this reads files, signs, and prints.

use crate::files::{self, FileKind};
use anyhow::{anyhow, bail, Result};
use std::path::{Path, PathBuf};

#[derive(clap::Subcommand, Debug)]
pub enum ChangeCommand {
    /// Sign a change of a store's net with an engineer's key (registry: `net_changes =
    /// true`): the request names the net now in force by its digest and the new net whole.
    Propose {
        /// The engineer's key file.
        #[arg(long)]
        key: PathBuf,
        /// The node's store: its deployment and the net in force are read from it.
        #[arg(long)]
        db: PathBuf,
        /// The new net file.
        #[arg(long)]
        net: PathBuf,
        /// The deployment's input space the new net is to be verified over (signed with it:
        /// whoever applies the change cannot pick another).
        #[arg(long)]
        space: PathBuf,
        /// Why (recorded with the change).
        #[arg(long)]
        reason: String,
        /// A value never used before for a change of this store.
        #[arg(long)]
        nonce: String,
        /// Where to write the request (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Apply a signed change to a store's node: admitted by its registry, compiled, verified
    /// over the deployment's input space, applied at the node's clock with its marking carried
    /// over, and recorded; refused (and recorded so) otherwise, with the counterexample of a
    /// property it breaks. There is no way to skip a check.
    Apply {
        /// The node's store (verified first; the change, applied or refused, is recorded in it).
        #[arg(long)]
        db: PathBuf,
        /// The signed request (`gswarm net propose`).
        #[arg(long)]
        change: PathBuf,
        /// The deployment's input space (e.g. verify/coastal-schedule.toml).
        #[arg(long)]
        space: PathBuf,
    },
    /// The registry line that fixes `space` as the input space every change of the net is
    /// verified over (`change_space`, the BLAKE3 of its text): the registry's keeper sets it,
    /// not the engineer who signs a change.
    Space {
        /// The input space file (e.g. verify/coastal-schedule.toml).
        space: PathBuf,
    },
    /// Each change of a store's net, applied or refused, as a unified diff against the net
    /// it replaced, with who signed it and why; or the diff of two net files.
    Diff {
        /// The store whose changes to show.
        #[arg(long, conflicts_with_all = ["before", "after"])]
        db: Option<PathBuf>,
        /// A net file …
        #[arg(requires = "after")]
        before: Option<PathBuf>,
        /// … and another.
        after: Option<PathBuf>,
    },
}

use netspec::edit::unified;

pub fn run(c: ChangeCommand) -> Result<()> {
    match c {
        ChangeCommand::Propose {
            key,
            db,
            net,
            space,
            reason,
            nonce,
            out,
        } => {
            if tbcspn::has_unprintable(&reason) || tbcspn::has_unprintable(&nonce) {
                bail!(
                    "the reason and the nonce are shown to whoever reviews the change: they may \
                     hold no control or invisible character"
                );
            }
            let key = files::key(&key)?;
            let space = files::read(&space, FileKind::Space)?;
            let after = files::read(&net, FileKind::Net)?;
            netspec::parse_net(&net.display().to_string(), &after).map_err(|e| anyhow!("{e}"))?;
            let (_, r) = crate::open_verified(&db, &crate::AnchorArgs::default())?;
            let issued = r.deployment.utc(r.engine.now());
            let c = authority::NetChange::sign(
                &key,
                &r.deployment,
                &r.net_in_force,
                &after,
                &space,
                &reason,
                &nonce,
                issued,
            );
            match out {
                Some(p) => std::fs::write(&p, c.to_json() + "\n")
                    .map_err(|e| anyhow!("{}: {e}", p.display()))?,
                None => outln!("{}", c.to_json())?,
            }
            Ok(())
        }
        ChangeCommand::Apply { db, change, space } => apply(&db, &change, &space),
        ChangeCommand::Space { space } => {
            let text = files::read(&space, FileKind::Space)?;
            verify::parse_space(&space.display().to_string(), &text).map_err(|e| anyhow!("{e}"))?;
            outln!("change_space = \"{}\"", authority::net_digest(&text))?;
            Ok(())
        }
        ChangeCommand::Diff { db, before, after } => match (db, before, after) {
            (Some(db), _, _) => diff_store(&db),
            (None, Some(a), Some(b)) => {
                let (ta, tb) = (
                    files::read(&a, FileKind::Net)?,
                    files::read(&b, FileKind::Net)?,
                );
                out!(
                    "{}",
                    unified(&ta, &tb, &a.display().to_string(), &b.display().to_string())
                )?;
                Ok(())
            }
            _ => bail!("gswarm net diff needs --db DB, or two net files"),
        },
    }
}

fn apply(db: &Path, change: &Path, space: &Path) -> Result<()> {
    // Read no more than a request may hold (a larger one is refused, and recorded so).
    let mut request = String::new();
    let file = std::fs::File::open(change).map_err(|e| anyhow!("{}: {e}", change.display()))?;
    std::io::Read::read_to_string(
        &mut std::io::Read::take(file, node::MAX_INPUT_BYTES as u64 + 1),
        &mut request,
    )
    .map_err(|e| anyhow!("{}: {e}", change.display()))?;
    let space_text = files::read(space, FileKind::Space)?;
    verify::parse_space(&space.display().to_string(), &space_text).map_err(|e| anyhow!("{e}"))?;
    let (_, r) = crate::open_verified(db, &crate::AnchorArgs::default())?;
    let registry = r
        .registry
        .clone()
        .ok_or_else(|| anyhow!("{}: no registry recorded", db.display()))?;
    // Nothing is delivered from here: a mission the store holds undelivered stays so, for
    // the node itself to deliver when it next runs.
    let (mut n, _) = node::Node::start_as(
        db,
        "net",
        &r.net_text,
        &registry,
        Some(&r.deployment),
        Box::new(|_, _, _| false),
    )
    .map_err(|e| anyhow!("{}: {e}", db.display()))?;
    let outcome = n
        .change_net(request.trim(), &space_text)
        .map_err(|e| anyhow!("{}: {e}", db.display()))?;
    n.flush().map_err(|e| anyhow!("{e}"))?;
    match outcome {
        node::NetChangeOutcome::Applied { version } => {
            outln!(
                "applied: the net of {} is now version {version}, from {:.3} s",
                db.display(),
                n.engine().now().as_secs_f64()
            )?;
            Ok(())
        }
        node::NetChangeOutcome::Refused {
            why,
            counterexample,
        } => {
            if let Some(cx) = counterexample {
                // A closed standard output must not turn the refusal into a success (the
                // binary takes a broken pipe as a reader that had enough).
                let _ = outln!("counterexample (input lines; `gswarm run --net NEW --events FILE` replays it):\n{cx}");
            }
            bail!("refused (recorded in {}): {why}", db.display())
        }
    }
}

/// `s` with every control or invisible character but the newline written as its code.
fn shown(s: &str) -> std::borrow::Cow<'_, str> {
    tbcspn::escape_unprintable(s, true)
}

fn diff_store(db: &Path) -> Result<()> {
    let (entries, r) = crate::open_verified(db, &crate::AnchorArgs::default())?;
    let history = node::explain::net_history(&r.net_text, &entries);
    for h in &history {
        let verdict = match (&h.applied, &h.refused) {
            (Some(v), _) => format!("applied as version {v}"),
            (None, Some(why)) => format!("refused: {why}"),
            (None, None) => "refused".to_string(),
        };
        // A refused request is recorded as it came, whatever it holds: its text is shown
        // with control and invisible characters as their codes, so that no request can
        // write on the reviewer's terminal (an outside review's cleared it and forged a
        // "signed by" line).
        outln!(
            "== store entry {} at {:.3} s: {}",
            h.seq,
            h.t_us as f64 / 1e6,
            shown(&verdict)
        )?;
        if let Some(c) = &h.change {
            outln!(
                "   signed by {} ({}): {}",
                shown(&c.signed_by),
                shown(&c.key_id),
                shown(&c.reason)
            )?;
        }
        out!("{}", shown(&h.diff))?;
    }
    if history.is_empty() {
        outln!("{}: the net was never changed", db.display())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    /// What `net diff` prints of a stored request holds no raw control character.
    #[test]
    fn a_stored_requests_text_is_shown_with_its_control_characters_as_codes() {
        assert_eq!(
            super::shown("ok\u{202e}evil\u{1b}[2J\nnext"),
            "ok\\u{202e}evil\\u{1b}[2J\nnext"
        );
        assert_eq!(super::shown("plain"), "plain");
    }
}
