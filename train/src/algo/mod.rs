//! The PPO/GPO family on one PPO core: each algorithm is a row of [`Spec`].

pub mod gae;
pub mod gpo;
pub mod ppo;
pub mod update;

use serde::{Deserialize, Serialize};

/// Who collects the rollouts (the behaviour policy β = that role's old policy).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Role {
    /// The privileged guider μ(a|s, o).
    Guider,
    /// The deployable learner π(a|o).
    Learner,
}

/// How the guider is trained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GuiderLoss {
    /// No guider.
    None,
    /// PPO on the behaviour data: `L1`.
    Ppo,
    /// `L1 + α·KL(μ ‖ π̂)` with adaptive α (GPO-penalty family).
    Penalty,
    /// Double clip plus masked `KL(μ ‖ π̂)` (GPO-clip).
    DoubleClip,
}

/// The weight of the learner's RL term `L4`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RlWeight {
    /// No RL term.
    Zero,
    /// Plain PPO (weight 1).
    One,
    /// The adaptive α of GPO-penalty.
    Alpha,
    /// A fixed coefficient (`rl_coef`; GPO-clip).
    Fixed,
    /// ADVISOR's per-sample `1 − w` (and `w` on BC).
    Advisor,
}

/// What an algorithm trains and how (GPO.md's table of co-training algorithms).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Spec {
    /// Behaviour policy.
    pub behaviour: Role,
    /// Whether the critic sees the guider's input `[s, o]` (else `o`).
    pub privileged_critic: bool,
    /// Guider objective.
    pub guider: GuiderLoss,
    /// Whether the learner imitates the guider: `L2 = KL(μ̂ ‖ π)`.
    pub learner_bc: bool,
    /// Weight of the learner's PPO term on the behaviour data.
    pub learner_rl: RlWeight,
}

/// The algorithms, by their command-line names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algo {
    /// PPO on the learner alone, critic `V(o)`.
    Ppo,
    /// PPO on the learner with an asymmetric critic `V(s, o)`.
    PpoAsym,
    /// Guider by PPO on its own data, learner by behaviour cloning (no backtracking).
    PpoBc,
    /// Adaptive asymmetric DAgger with λ = 0: learner acts, guider by PPO, learner by BC.
    A2d,
    /// ADVISOR adapted to co-training: BC and PPO on the learner weighted by `w = exp(−α·KL(μ ‖ π_aux))`.
    AdvisorCo,
    /// GPO-penalty without the learner's RL term.
    GpoNaive,
    /// GPO with the adaptive KL penalty.
    GpoPenalty,
    /// GPO with the double clip and masked backtracking.
    GpoClip,
    /// GPO-penalty without the learner's BC term.
    GpoAblation,
}

impl Algo {
    /// All algorithms, in `gpo algos` order.
    pub const ALL: [Algo; 9] = [
        Algo::Ppo,
        Algo::PpoAsym,
        Algo::PpoBc,
        Algo::A2d,
        Algo::AdvisorCo,
        Algo::GpoNaive,
        Algo::GpoPenalty,
        Algo::GpoClip,
        Algo::GpoAblation,
    ];

    /// Command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Ppo => "ppo",
            Algo::PpoAsym => "ppo-asym",
            Algo::PpoBc => "ppo-bc",
            Algo::A2d => "a2d",
            Algo::AdvisorCo => "advisor-co",
            Algo::GpoNaive => "gpo-naive",
            Algo::GpoPenalty => "gpo-penalty",
            Algo::GpoClip => "gpo-clip",
            Algo::GpoAblation => "gpo-ablation",
        }
    }

    /// One-line description for `gpo algos`.
    pub fn description(self) -> &'static str {
        match self {
            Algo::Ppo => "PPO on the learner alone; critic V(o)",
            Algo::PpoAsym => "PPO on the learner with an asymmetric critic V(s, o)",
            Algo::PpoBc => {
                "guider trained by PPO on its own rollouts, learner clones it (no backtracking)"
            }
            Algo::A2d => {
                "A2D (λ = 0): learner acts, guider by PPO on its data, learner by BC; critic V(o)"
            }
            Algo::AdvisorCo => {
                "ADVISOR for co-training: learner BC/PPO mix weighted by exp(−α·KL(μ‖π_aux))"
            }
            Algo::GpoNaive => "GPO-penalty without the learner's RL term (supervision only)",
            Algo::GpoPenalty => {
                "GPO: guider PPO + adaptive α·KL(μ‖π̂) backtracking; learner BC + α·PPO"
            }
            Algo::GpoClip => {
                "GPO: guider double clip + masked backtracking; learner BC + fixed α·PPO"
            }
            Algo::GpoAblation => "GPO-penalty without the learner's BC term",
        }
    }

    /// Parses a command-line name.
    pub fn parse(name: &str) -> Option<Algo> {
        Algo::ALL.into_iter().find(|a| a.name() == name)
    }

    /// The algorithm's row of the table.
    pub fn spec(self) -> Spec {
        use GuiderLoss as G;
        use RlWeight as W;
        use Role::{Guider, Learner};
        let s = |behaviour, privileged_critic, guider, learner_bc, learner_rl| Spec {
            behaviour,
            privileged_critic,
            guider,
            learner_bc,
            learner_rl,
        };
        match self {
            Algo::Ppo => s(Learner, false, G::None, false, W::One),
            Algo::PpoAsym => s(Learner, true, G::None, false, W::One),
            Algo::PpoBc => s(Guider, true, G::Ppo, true, W::Zero),
            Algo::A2d => s(Learner, false, G::Ppo, true, W::Zero),
            Algo::AdvisorCo => s(Learner, false, G::Ppo, true, W::Advisor),
            Algo::GpoNaive => s(Guider, true, G::Penalty, true, W::Zero),
            Algo::GpoPenalty => s(Guider, true, G::Penalty, true, W::Alpha),
            Algo::GpoClip => s(Guider, true, G::DoubleClip, true, W::Fixed),
            Algo::GpoAblation => s(Guider, true, G::Penalty, false, W::Alpha),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_are_unique() {
        for a in Algo::ALL {
            assert_eq!(Algo::parse(a.name()), Some(a));
            let json = serde_json::to_string(&a).unwrap();
            assert_eq!(json, format!("\"{}\"", a.name()));
        }
    }

    #[test]
    fn table_matches_the_paper() {
        // Behaviour policy: the guider for PPO+BC and the GPO family, the learner otherwise.
        let guider_acts: Vec<&str> = Algo::ALL
            .iter()
            .filter(|a| a.spec().behaviour == Role::Guider)
            .map(|a| a.name())
            .collect();
        assert_eq!(
            guider_acts,
            [
                "ppo-bc",
                "gpo-naive",
                "gpo-penalty",
                "gpo-clip",
                "gpo-ablation"
            ]
        );
        // Asymmetric critic exactly where the paper's table has V(o_g).
        let asym: Vec<&str> = Algo::ALL
            .iter()
            .filter(|a| a.spec().privileged_critic)
            .map(|a| a.name())
            .collect();
        assert_eq!(
            asym,
            [
                "ppo-asym",
                "ppo-bc",
                "gpo-naive",
                "gpo-penalty",
                "gpo-clip",
                "gpo-ablation"
            ]
        );
        assert!(
            !Algo::GpoAblation.spec().learner_bc
                && Algo::GpoNaive.spec().learner_rl == RlWeight::Zero
        );
    }
}
