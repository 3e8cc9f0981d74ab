//! Supervisor agents: the only source of authority in the system.
//!
//! A supervisor reviews a ConfirmedThreat against its policy and issues an authorisation
//! token — approve or deny, always with who, why, scope and expiry. Rules of engagement are
//! checked first and cannot be overridden by anyone: no engagement over a no-engagement zone
//! or a civilian corridor, only allowed mission types, at most `missions_max` at once, and
//! only with a vehicle available. Then authority comes either from the policy's delegation
//! (mission class, area, period) or from an operator's answer.

use crate::policy::{Mode, Policy, ZoneKind};
use authority::{Deployment, Key, Polygon, Registered, Registry, Utc};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use tbcspn::{Position, Span, Time, Token, TokenDraft, TokenId, Value};

pub const AUTHORISATION_TOPIC: &str = "supervisor/authorisation";
/// The label the coastal net's authority place takes its decisions as (its `[[authority]]`).
pub const AUTHORISATION_LABEL: &str = "Authorisation";

/// The signing keys a supervisor's decisions are signed with, one per holder, and what each
/// may authorise: the supervisor's own key may only deny; the delegation's key approves its
/// mission class in its area and period; an operator's key approves interception anywhere
/// the rules of engagement allow.
///
/// `Keyring::simulated` derives every key from a seed, for simulation and tests, where runs
/// must be repeatable; a deployment loads operators' own key files instead.
#[derive(Debug)]
pub struct Keyring {
    seed: u64,
    keys: BTreeMap<String, (Key, Registered)>,
}

impl Keyring {
    pub fn simulated(seed: u64) -> Keyring {
        Keyring {
            seed,
            keys: BTreeMap::new(),
        }
    }
    fn key(
        &mut self,
        holder: &str,
        types: &[&str],
        area: Option<Polygon>,
        period: (Utc, Utc),
    ) -> &Key {
        let seed = self.seed;
        &self
            .keys
            .entry(holder.to_string())
            .or_insert_with(|| {
                // A key per (seed, holder), by BLAKE3's key derivation: repeatable, and no
                // two holders' keys related.
                let mut material = seed.to_le_bytes().to_vec();
                material.extend_from_slice(holder.as_bytes());
                let s = blake3::derive_key("guarded-swarms/agents/simulated-key/v1", &material);
                let k = Key::from_seed(&format!("{holder}/sim"), holder, s);
                let r = k.registration(types, area, period.0, period.1);
                (k, r)
            })
            .0
    }
    /// The standing delegation of `d` in `deployment`: `d.granted_by` (a person's key that may
    /// delegate its mission class) signs it for the delegated key `holder` (no authority of
    /// its own). Returns that key and the delegation's JSON text, carried in its decisions.
    fn delegated(
        &mut self,
        holder: &str,
        d: &crate::policy::Delegation,
        deployment: &Deployment,
    ) -> (&Key, String) {
        let everywhere = (Utc(0), Utc::END);
        let delegate = self.key(holder, &[], None, everywhere).id.clone();
        if let Some((_, r)) = self.keys.get_mut(holder) {
            r.delegated = true;
        }
        let person = self.key(&d.granted_by, &[d.mission_class.as_str()], None, everywhere);
        let signed = authority::Delegation::sign(
            person,
            authority::Delegation {
                format: String::new(),
                delegate,
                deployment: deployment.id.clone(),
                epoch: deployment.epoch,
                mission_types: vec![d.mission_class.clone()],
                area: Some(d.area.clone()),
                valid_from: deployment.epoch.plus_secs(d.from_s),
                valid_until: deployment.epoch.plus_secs(d.until_s),
                reason: d.reason.clone(),
                nonce: format!("{}/standing", d.granted_by),
                signed_by: String::new(),
                key_id: String::new(),
                signature: String::new(),
            },
        );
        if let Some((_, r)) = self.keys.get_mut(&d.granted_by) {
            r.may_delegate = true;
        }
        (&self.keys[holder].0, signed.to_json())
    }

    /// The registry of every key made so far.
    pub fn registry(&self) -> Registry {
        Registry {
            keys: self.keys.values().map(|(_, r)| r.clone()).collect(),
            ..Registry::default()
        }
    }
}

/// What the supervisor is asked to decide.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ThreatRequest {
    pub threat: TokenId,
    /// The threat token itself: the decision is signed for it (its id and digest).
    pub subject: Arc<Token>,
    /// The digest of the subject's evidence tree as the node's record holds it
    /// (`authority::evidence_digest`): what the decision is signed for.
    pub evidence: String,
    pub target: String,
    pub pos: Position,
    pub confidence: f64,
    pub at: Time,
    /// Evidence near the target says it may not be what it seems: a Remote ID that does not
    /// come from where it claims, or a cooperative broadcast nearby. Delegated authority
    /// does not cover a contested identity; only a person may decide it.
    pub contested: Option<String>,
}

/// What the supervisor knows of its resources when it decides.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Resources {
    pub missions_active: u32,
    /// Vehicles free and above the policy's battery floor.
    pub vehicles_available: u32,
}

/// An operator's answer.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct OperatorAnswer {
    pub approve: bool,
    pub who: String,
    pub reason: String,
}

/// A person on watch. The command line asks on the terminal; tests and Monte Carlo runs
/// script the answers.
pub trait Operator {
    fn decide(&mut self, req: &ThreatRequest) -> OperatorAnswer;
}

/// An operator who answers the same way every time: a test double and a Monte Carlo stand-in.
#[derive(Clone, Debug)]
pub struct Standing {
    pub answer: OperatorAnswer,
}

impl Operator for Standing {
    fn decide(&mut self, _req: &ThreatRequest) -> OperatorAnswer {
        self.answer.clone()
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Approve,
    Deny,
}

/// Why a request was denied, where the reason is the rules' rather than a person's.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "rule")]
pub enum Refusal {
    MissionTypeNotAllowed,
    NoEngagementZone { zone: String },
    CivilianCorridor { zone: String },
    MissionsMax { max: u32 },
    NoVehicle,
    OutsideDelegation,
    ContestedIdentity,
    NoOperator,
    Operator,
}

impl Refusal {
    /// A refusal for lack of capacity may be lifted later; the others stand.
    pub fn is_temporary(&self) -> bool {
        matches!(self, Refusal::MissionsMax { .. } | Refusal::NoVehicle)
    }
}

/// A decision, and the token that carries it into the net.
#[derive(Clone, Debug)]
pub struct Authorisation {
    pub verdict: Verdict,
    pub refusal: Option<Refusal>,
    pub who: String,
    pub reason: String,
    pub scope: String,
    /// When the decision takes effect (an operator takes time to answer).
    pub effective: Time,
    pub expires: Time,
    pub draft: TokenDraft,
}

/// A decision before it is signed.
struct Outcome {
    verdict: Verdict,
    refusal: Option<Refusal>,
    who: String,
    reason: String,
    scope: String,
    effective: Time,
}

#[derive(Debug)]
pub struct Supervisor {
    pub policy: Policy,
    pub keys: Keyring,
    /// The deployment its decisions are signed for (its id and epoch).
    pub deployment: Deployment,
    decided: u64,
}

/// The deployment the simulator's node runs as, unless told otherwise.
pub const SIM_DEPLOYMENT: &str = "guarded-swarms/simulator";

/// The UTC instant a simulated run's time 0 stands for (2027-06-01T00:00:00Z): simulated
/// decisions are signed, and simulated keys valid, in calendar time like real ones.
pub const SIM_EPOCH: Utc = Utc(1_811_808_000_000_000);

/// The simulator's deployment: [`SIM_DEPLOYMENT`] with its [`SIM_EPOCH`].
pub fn sim_deployment() -> Deployment {
    Deployment::new(SIM_DEPLOYMENT, SIM_EPOCH)
}

impl Supervisor {
    pub fn new(policy: Policy) -> Supervisor {
        Supervisor::with_keys(policy, Keyring::simulated(0))
    }
    pub fn with_keys(policy: Policy, keys: Keyring) -> Supervisor {
        Supervisor {
            policy,
            keys,
            deployment: sim_deployment(),
            decided: 0,
        }
    }

    pub fn decisions(&self) -> u64 {
        self.decided
    }

    /// Reviews one request. With no operator, what needs a person is denied.
    pub fn review(
        &mut self,
        req: &ThreatRequest,
        res: Resources,
        operator: Option<&mut dyn Operator>,
    ) -> Authorisation {
        self.decided += 1;
        let outcome = match self.rule_refusal(req, res) {
            Some((why, reason, scope)) => self.deny(req, why, reason, scope),
            None => self.decide(req, operator),
        };
        self.sign(req, outcome)
    }

    fn deny(&self, req: &ThreatRequest, why: Refusal, reason: String, scope: &str) -> Outcome {
        Outcome {
            verdict: Verdict::Deny,
            refusal: Some(why),
            who: format!("supervisor:{}", self.policy.supervisor.name),
            reason,
            scope: scope.to_string(),
            effective: req.at,
        }
    }

    /// The rules no one may waive, in order: the mission type, the zones, the mission
    /// limit, a vehicle to fly it. Returns the refusal, its reason and its scope.
    fn rule_refusal<'p>(
        &'p self,
        req: &ThreatRequest,
        res: Resources,
    ) -> Option<(Refusal, String, &'p str)> {
        let rules = &self.policy.supervisor;
        let (e, n) = (req.pos.e_m, req.pos.n_m);
        if !rules.mission_types.iter().any(|m| m == "intercept") {
            return Some((
                Refusal::MissionTypeNotAllowed,
                "interception is not an allowed mission type".into(),
                "rules",
            ));
        }
        if let Some(z) = self.policy.zones.iter().find(|z| z.polygon.contains(e, n)) {
            let zone = z.name.clone();
            let (why, what) = match z.kind {
                ZoneKind::NoEngagement => {
                    (Refusal::NoEngagementZone { zone }, "no-engagement zone")
                }
                ZoneKind::CivilianCorridor => {
                    (Refusal::CivilianCorridor { zone }, "civilian corridor")
                }
            };
            let reason = format!("target is inside the {what} {:?}", z.name);
            return Some((why, reason, &z.name));
        }
        if res.missions_active >= rules.missions_max {
            let reason = format!(
                "{} missions already active (max {})",
                res.missions_active, rules.missions_max
            );
            let why = Refusal::MissionsMax {
                max: rules.missions_max,
            };
            return Some((why, reason, "rules"));
        }
        if res.vehicles_available == 0 {
            let reason = format!(
                "no vehicle free with battery >= {:.0}%",
                rules.battery_min * 100.0
            );
            return Some((Refusal::NoVehicle, reason, "resources"));
        }
        None
    }

    /// Who decides a request the rules allow: the delegation when it covers it, else the
    /// operator on watch, else nobody (a denial naming why a person was needed).
    fn decide(&self, req: &ThreatRequest, operator: Option<&mut dyn Operator>) -> Outcome {
        let rules = &self.policy.supervisor;
        let (e, n) = (req.pos.e_m, req.pos.n_m);
        let t = req.at.as_secs_f64();
        let delegated = match (&self.policy.delegation, rules.mode) {
            (Some(d), Mode::Delegated)
                if d.mission_class == "intercept"
                    && d.area.contains(e, n)
                    && (d.from_s..=d.until_s).contains(&t)
                    && req.contested.is_none() =>
            {
                Some(d)
            }
            _ => None,
        };
        match (delegated, operator) {
            (Some(d), _) => Outcome {
                verdict: Verdict::Approve,
                refusal: None,
                who: format!("delegation:{}", d.granted_by),
                reason: format!("{} (delegated to {})", d.reason, rules.name),
                scope: "delegation.area".to_string(),
                effective: req.at,
            },
            (None, Some(op)) => {
                let a = op.decide(req);
                let delay = Span::from_secs_f64(rules.operator_delay_s).unwrap_or(Span(0));
                Outcome {
                    verdict: if a.approve { Verdict::Approve } else { Verdict::Deny },
                    refusal: (!a.approve).then_some(Refusal::Operator),
                    who: format!("operator:{}", a.who),
                    reason: a.reason,
                    scope: "target".to_string(),
                    effective: req.at.plus(delay),
                }
            }
            (None, None) => match rules.mode {
                Mode::Delegated if req.contested.is_some() => self.deny(
                    req,
                    Refusal::ContestedIdentity,
                    format!(
                        "identity contested ({}): delegation does not cover it and no operator is on watch",
                        req.contested.as_deref().unwrap_or("")
                    ),
                    "target",
                ),
                Mode::Delegated => self.deny(
                    req,
                    Refusal::OutsideDelegation,
                    "outside the delegated envelope and no operator on watch".into(),
                    "delegation.area",
                ),
                Mode::Human => self.deny(
                    req,
                    Refusal::NoOperator,
                    "no operator on watch".into(),
                    "target",
                ),
            },
        }
    }

    /// The decision signed by the key of whoever made it, as the token that carries it.
    fn sign(&mut self, req: &ThreatRequest, o: Outcome) -> Authorisation {
        let rules = &self.policy.supervisor;
        let expires = o
            .effective
            .plus(Span::from_secs_f64(rules.authorisation_ttl_s).unwrap_or(Span(0)));
        let decision = match o.verdict {
            Verdict::Approve => "approve",
            Verdict::Deny => "deny",
        };
        let everywhere = (Utc(0), Utc::END);
        let (key, delegation) = if let Some(d) = o
            .who
            .strip_prefix("delegation:")
            .and(self.policy.delegation.as_ref())
        {
            let (k, text) = self.keys.delegated(&o.who, d, &self.deployment);
            (k, Some(text))
        } else if o.who.starts_with("operator:") {
            (
                self.keys.key(&o.who, &["intercept"], None, everywhere),
                None,
            )
        } else {
            (self.keys.key(&o.who, &[], None, everywhere), None)
        };
        let mut grant = authority::grant_for(
            &req.subject,
            req.evidence.clone(),
            &self.deployment,
            decision,
            "intercept",
            &o.reason,
            self.deployment.utc(o.effective),
            self.deployment.utc(expires),
            &format!("{}/{}", o.who, self.decided),
        );
        grant.delegation = delegation;
        let draft = authority::sign_as(
            key,
            &grant,
            AUTHORISATION_LABEL,
            AUTHORISATION_TOPIC,
            vec![
                ("threat", Value::Int(req.threat.0 as i64)),
                ("scope", Value::str(&o.scope)),
                ("supervisor", Value::str(&rules.name)),
            ],
        );
        Authorisation {
            verdict: o.verdict,
            refusal: o.refusal,
            who: o.who,
            reason: o.reason,
            scope: o.scope,
            effective: o.effective,
            expires,
            draft,
        }
    }
}
