//! The closed sets of values the command line takes, as types: clap lists them in `--help`
//! and refuses anything else with the list, and each maps to the library's own type here, in
//! one place (they were strings matched again where they were used).

use clap::ValueEnum;

/// `gswarm run --strategy`: how a simulator scenario fuses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum StrategyArg {
    #[default]
    TbCspn,
    Opportunistic,
    SingleSensor,
}

impl StrategyArg {
    pub fn strategy(self) -> sim::Strategy {
        match self {
            StrategyArg::TbCspn => sim::Strategy::TbCspn,
            StrategyArg::Opportunistic => sim::Strategy::Opportunistic,
            StrategyArg::SingleSensor => sim::Strategy::SingleSensor,
        }
    }
}

/// `gswarm run --supervisor`: who decides a simulator scenario's threats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SupervisorArg {
    /// Every ConfirmedThreat waits for an operator's answer on the terminal.
    Human,
    /// The policy's delegation decides inside its envelope.
    Delegated,
}

impl SupervisorArg {
    pub fn mode(self) -> agents::policy::Mode {
        match self {
            SupervisorArg::Human => agents::policy::Mode::Human,
            SupervisorArg::Delegated => agents::policy::Mode::Delegated,
        }
    }
}

/// `gswarm serve --faults`: a fault plan for the console's simulated executors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FaultsArg {
    /// uav-1's controller attacks its motors once tasked.
    CompromisedWorker,
}

impl FaultsArg {
    pub fn plan(self) -> scenario::FaultPlan {
        match self {
            FaultsArg::CompromisedWorker => scenario::COMPROMISED_UAV1,
        }
    }
}

/// `gswarm users add --role`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum RoleArg {
    /// May authorise.
    Operator,
    /// May look.
    Viewer,
    /// May change the net (signed, verified before it applies); decides nothing.
    Engineer,
}

impl RoleArg {
    pub fn role(self) -> webconsole::users::Role {
        match self {
            RoleArg::Operator => webconsole::users::Role::Operator,
            RoleArg::Viewer => webconsole::users::Role::Viewer,
            RoleArg::Engineer => webconsole::users::Role::Engineer,
        }
    }
}

/// `gswarm auth sign --decision`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DecisionArg {
    Approve,
    /// A denial needs no mission scope.
    Deny,
}

impl DecisionArg {
    /// The decision as the signed form spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            DecisionArg::Approve => "approve",
            DecisionArg::Deny => "deny",
        }
    }
}

impl std::fmt::Display for DecisionArg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `gswarm bench scale --bus`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BusArg {
    /// The in-process router.
    Local,
    /// Every node its own Zenoh session, all clients of one router on 127.0.0.1.
    Zenoh,
}
