//! The PPO/GPO family on one PPO core: each algorithm is a row of [`Spec`].
//!
//! Two kinds: co-training algorithms, which train their guider (if any)
//! with the learner, and teacher-first ones, which are given a pre-trained
//! privileged teacher (`gpo train --teacher CHECKPOINT`) and never change it.

pub mod dagger;
pub mod elf;
pub mod gae;
pub mod gpo;
mod loss;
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
    /// ELF's follower π_f(a|o), which acts on alternate iterations.
    Follower,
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
    /// A pre-trained teacher μ(a|s), loaded and frozen: the supervision
    /// (and, where it acts, the behaviour policy) of the teacher-first baselines.
    Teacher,
}

impl GuiderLoss {
    /// Whether the algorithm trains a guider network of its own.
    pub fn trains_guider(self) -> bool {
        matches!(
            self,
            GuiderLoss::Ppo | GuiderLoss::Penalty | GuiderLoss::DoubleClip
        )
    }
}

/// ELF's follower, if the algorithm has one: what its value function sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Follower {
    /// No follower.
    None,
    /// `V^{π_f}(o)` (ELF).
    Obs,
    /// `V^{π_f}(s, o)` (ELF-asym: the follower is never deployed).
    Privileged,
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
    /// ELF's follower and its shaping potential.
    pub follower: Follower,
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
    /// DAgger (teacher-first): the teacher acts in the first iteration, the
    /// learner afterwards (β₁ = 1, βᵢ = 0); the learner clones the teacher's labels.
    Dagger,
    /// PPO+BC-t (teacher-first): the learner acts and is trained by PPO
    /// (critic `V(s, o)`) plus cloning of the teacher.
    PpoBcT,
    /// ADVISOR (teacher-first): BC weighted by `w = exp(−α·KL(μ ‖ π_aux))`, PPO by `1 − w`.
    Advisor,
    /// ELF (teacher-first): a follower clones the teacher; the deployed
    /// explorer is trained by PPO on rewards shaped by the follower's value `V^{π_f}(o)`.
    Elf,
    /// ELF with the follower's value on the privileged input `V^{π_f}(s, o)`.
    ElfAsym,
    /// L2T-PPO (teacher-first): the teacher acts; the learner is trained by
    /// PPO on the teacher's data (critic `V(s, o)`) plus cloning.
    L2tPpo,
}

impl Algo {
    /// All algorithms, in `gpo algos` order: co-training, then teacher-first.
    pub const ALL: [Algo; 15] = {
        let mut all = [Algo::Ppo; 15];
        let mut i = 0;
        while i < all.len() {
            all[i] = if i < 9 {
                Algo::CO_TRAINING[i]
            } else {
                Algo::TEACHER_FIRST[i - 9]
            };
            i += 1;
        }
        all
    };

    /// The teacher-first baselines: they need `--teacher`.
    pub const TEACHER_FIRST: [Algo; 6] = [
        Algo::Dagger,
        Algo::PpoBcT,
        Algo::Advisor,
        Algo::Elf,
        Algo::ElfAsym,
        Algo::L2tPpo,
    ];

    /// The algorithms that train from scratch (no teacher).
    pub const CO_TRAINING: [Algo; 9] = [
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
            Algo::Dagger => "dagger",
            Algo::PpoBcT => "ppo-bc-t",
            Algo::Advisor => "advisor",
            Algo::Elf => "elf",
            Algo::ElfAsym => "elf-asym",
            Algo::L2tPpo => "l2t-ppo",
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
            Algo::Dagger => {
                "teacher-first DAgger: teacher acts in iteration 1, then the learner; learner clones the teacher on every state visited so far (aggregated)"
            }
            Algo::PpoBcT => "teacher-first PPO+BC: learner acts, PPO with critic V(s, o) + cloning",
            Algo::Advisor => {
                "teacher-first ADVISOR: BC weighted by exp(−α·KL(μ‖π_aux)), PPO by the rest"
            }
            Algo::Elf => {
                "teacher-first ELF: follower clones, explorer PPO on rewards shaped by V_f(o)"
            }
            Algo::ElfAsym => "ELF with the follower's value on the privileged input, V_f(s, o)",
            Algo::L2tPpo => {
                "teacher-first L2T-PPO: teacher acts, learner PPO on its data (critic V(s, o)) + cloning"
            }
        }
    }

    /// Whether the algorithm needs a pre-trained teacher (`--teacher`).
    pub fn needs_teacher(self) -> bool {
        self.spec().guider == GuiderLoss::Teacher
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
            follower: Follower::None,
        };
        let elf = |follower| Spec {
            follower,
            ..s(Learner, false, G::Teacher, false, W::One)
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
            // The paper's appendix: the learner's PPO term at weight 1 (the
            // adaptive α, which starts at 0, would leave the learner with no
            // gradient until the KL first passes its target).
            Algo::GpoAblation => s(Guider, true, G::Penalty, false, W::One),
            Algo::Dagger => s(Learner, false, G::Teacher, true, W::Zero),
            Algo::PpoBcT => s(Learner, true, G::Teacher, true, W::One),
            Algo::Advisor => s(Learner, false, G::Teacher, true, W::Advisor),
            Algo::Elf => elf(Follower::Obs),
            Algo::ElfAsym => elf(Follower::Privileged),
            Algo::L2tPpo => s(Guider, true, G::Teacher, true, W::One),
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
                "gpo-ablation",
                "l2t-ppo"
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
                "gpo-ablation",
                "ppo-bc-t",
                "l2t-ppo"
            ]
        );
        assert!(
            !Algo::GpoAblation.spec().learner_bc
                && Algo::GpoAblation.spec().learner_rl == RlWeight::One
                && Algo::GpoNaive.spec().learner_rl == RlWeight::Zero
        );
    }

    #[test]
    fn teacher_first_algorithms_are_exactly_those_that_need_a_teacher() {
        let all: Vec<Algo> = Algo::CO_TRAINING
            .into_iter()
            .chain(Algo::TEACHER_FIRST)
            .collect();
        assert_eq!(all, Algo::ALL);
        for a in Algo::ALL {
            assert_eq!(
                a.needs_teacher(),
                Algo::TEACHER_FIRST.contains(&a),
                "{}",
                a.name()
            );
            // A teacher is never trained: no guider network of their own.
            assert!(!(a.needs_teacher() && a.spec().guider.trains_guider()));
        }
        // Only ELF and ELF-asym have a follower; only ELF-asym's value is privileged.
        let followers: Vec<(&str, Follower)> = Algo::ALL
            .iter()
            .filter(|a| a.spec().follower != Follower::None)
            .map(|a| (a.name(), a.spec().follower))
            .collect();
        assert_eq!(
            followers,
            [("elf", Follower::Obs), ("elf-asym", Follower::Privileged)]
        );
        // The ELF explorer is PPO alone; DAgger clones alone; ADVISOR mixes.
        let elf = Algo::Elf.spec();
        assert!(!elf.learner_bc && elf.learner_rl == RlWeight::One);
        let d = Algo::Dagger.spec();
        assert!(d.learner_bc && d.learner_rl == RlWeight::Zero);
        assert_eq!(Algo::Advisor.spec().learner_rl, RlWeight::Advisor);
    }
}
