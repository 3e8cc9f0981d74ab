//! What the scenario tests read off a run.

use scenario::RunOutput;
use tbcspn::EventBody;

/// How many times `transition` fired in the run.
pub fn fired(out: &RunOutput, transition: &str) -> usize {
    out.record
        .events()
        .iter()
        .filter(|e| matches!(&e.body, EventBody::Fired(f) if &**f.transition() == transition))
        .count()
}
