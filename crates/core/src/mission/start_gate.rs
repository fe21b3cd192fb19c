//! What a take-off waits for besides the vehicle's position, GPS and battery: the autopilot's
//! own pre-arm checks, and, for an automatic start, a companion-loss setting that brings the
//! drone home if sarpilot dies.

/// What the autopilot does by itself if sarpilot dies in flight, as its parameters say.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CompanionLoss {
    /// It flies home by itself when sarpilot goes silent.
    pub comes_home: bool,
    /// What it does, naming its parameters; when it would not come home, which parameter to
    /// set and to what.
    pub summary: String,
    /// The change that would bring it home, short enough for a STATUSTEXT ("set
    /// COM_OBL_RC_ACT 3"); empty when it comes home.
    pub fix: String,
}

impl CompanionLoss {
    pub fn comes_home(summary: impl Into<String>) -> Self {
        Self {
            comes_home: true,
            summary: summary.into(),
            fix: String::new(),
        }
    }

    pub fn stays_out(summary: impl Into<String>, fix: impl Into<String>) -> Self {
        Self {
            comes_home: false,
            summary: summary.into(),
            fix: fix.into(),
        }
    }
}

/// An autopilot whose SYS_STATUS does not say its pre-arm checks pass is not asked to arm for
/// this long (it would refuse); then it is, in case it never sets the bit (PX4 before its
/// health report, 1.14), and a refusal says why.
pub const PREARM_PATIENCE_S: f64 = 60.0;

/// The gate's state.
#[derive(Debug, Clone, Default)]
pub(super) struct StartGate {
    /// The host reads the companion-loss parameters: an automatic start waits for them.
    pub check_companion_loss: bool,
    /// The configuration accepts a setting that would not bring the drone home
    /// (`[control] accept_unsafe_companion_loss`).
    pub accept_unsafe: bool,
    pub companion_loss: Option<CompanionLoss>,
    refusal_told: bool,
    acceptance_told: bool,
    prearm_waiting_since: Option<f64>,
}

/// What the gate says now.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Gate {
    Open,
    /// Not yet; the text, once, for the log (info).
    Wait(Option<String>),
    /// An automatic start refused, the text once (a warning, and the ground is told).
    Refuse(Option<String>),
    /// Open, with a warning once: the configuration accepts an unsafe setting.
    OpenAccepted(Option<String>),
}

impl StartGate {
    /// At `now`, for an automatic start (`automatic`: no operator asked), with the
    /// autopilot's pre-arm verdict (`None`: no SYS_STATUS yet, waited for as a failure).
    pub fn check(&mut self, automatic: bool, prearm_ok: Option<bool>, now: f64) -> Gate {
        if automatic && self.check_companion_loss {
            match &self.companion_loss {
                None => return Gate::Wait(None),
                Some(c) if !c.comes_home && !self.accept_unsafe => {
                    let told = std::mem::replace(&mut self.refusal_told, true);
                    return Gate::Refuse((!told).then(|| {
                        format!(
                            "not taking off automatically: {}; or accept it with [control] \
                             accept_unsafe_companion_loss = true",
                            c.summary
                        )
                    }));
                }
                _ => {}
            }
        }
        if prearm_ok != Some(true) {
            let since = *self.prearm_waiting_since.get_or_insert(now);
            if now - since < PREARM_PATIENCE_S {
                return Gate::Wait((since == now).then(|| {
                    "waiting for the autopilot's own pre-arm checks (SYS_STATUS)".to_string()
                }));
            }
        } else {
            self.prearm_waiting_since = None;
        }
        match &self.companion_loss {
            Some(c) if automatic && !c.comes_home => {
                let told = std::mem::replace(&mut self.acceptance_told, true);
                Gate::OpenAccepted((!told).then(|| {
                    format!(
                        "taking off although {} ([control] accept_unsafe_companion_loss)",
                        c.summary
                    )
                }))
            }
            _ => Gate::Open,
        }
    }

    /// A new verdict (at every link-up): a refusal is told again if it still holds.
    pub fn set_companion_loss(&mut self, verdict: CompanionLoss) {
        if self.companion_loss.as_ref() != Some(&verdict) {
            self.refusal_told = false;
            self.acceptance_told = false;
        }
        self.companion_loss = Some(verdict);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_automatic_start_waits_for_the_verdict_and_refuses_an_unsafe_one_once() {
        let mut gate = StartGate {
            check_companion_loss: true,
            ..StartGate::default()
        };
        assert_eq!(gate.check(true, Some(true), 0.0), Gate::Wait(None));
        // An operator's start does not wait for it.
        assert_eq!(gate.check(false, Some(true), 0.0), Gate::Open);
        gate.set_companion_loss(CompanionLoss::stays_out("X 0", "set X 1"));
        assert!(
            matches!(gate.check(true, Some(true), 1.0), Gate::Refuse(Some(t)) if t.contains("X 0"))
        );
        assert_eq!(gate.check(true, Some(true), 2.0), Gate::Refuse(None));
        gate.accept_unsafe = true;
        assert!(matches!(
            gate.check(true, Some(true), 3.0),
            Gate::OpenAccepted(Some(_))
        ));
        gate.set_companion_loss(CompanionLoss::comes_home("home"));
        assert_eq!(gate.check(true, Some(true), 4.0), Gate::Open);
    }

    #[test]
    fn failing_prearm_checks_hold_the_take_off_for_a_while() {
        let mut gate = StartGate::default();
        assert!(matches!(
            gate.check(true, Some(false), 10.0),
            Gate::Wait(Some(_))
        ));
        assert_eq!(gate.check(true, Some(false), 20.0), Gate::Wait(None));
        assert_eq!(
            gate.check(true, Some(false), 10.0 + PREARM_PATIENCE_S),
            Gate::Open
        );
        assert_eq!(gate.check(true, Some(true), 80.0), Gate::Open);
        // No SYS_STATUS yet is not a pass.
        assert!(matches!(gate.check(true, None, 81.0), Gate::Wait(Some(_))));
    }
}
