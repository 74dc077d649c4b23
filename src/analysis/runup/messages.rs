//! What a run-up's analysis publishes as it goes: order points, the alarms (raised over
//! their limit, cleared below `ALARM_CLEAR` of it), the balance estimate and the critical
//! speeds' checks, as results messages.

use super::*;

impl RunupAnalysis {
    pub(super) fn order_message(&self, channel: &str, p: &OrderPoint) -> ResultMessage {
        ResultMessage::Order(pb::OrderPoint {
            t_ns: self.t_ns(p.time_s),
            channel: channel.to_string(),
            order: p.order,
            time_s: p.time_s,
            speed_rpm: p.speed_rpm,
            amplitude: p.amplitude,
            phase_deg: p.phase_deg,
            predicted_amplitude: 0.0,
        })
    }

    /// An alarm's limit held against `value` now (see `alarm_at`).
    pub(super) fn alarm(
        &mut self,
        kind: &'static str,
        s: (f64, f64),
        value: f64,
        limit: f64,
        message: impl FnOnce() -> String,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        let seq = self.next_alarm_seq();
        self.alarm_at(seq, kind, s, value, limit, message, out);
    }

    /// The place of the next alarm check in the order of all of them.
    pub(super) fn next_alarm_seq(&mut self) -> u64 {
        self.alarm_calls += 1;
        self.alarm_calls
    }

    /// An alarm's limit held against `value` at place `seq` of the checks: a check made late
    /// (one that waited for the Campbell predictions) lists its alarm where it would have
    /// stood.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn alarm_at(
        &mut self,
        seq: u64,
        kind: &'static str,
        (time_s, speed_rpm): (f64, f64),
        value: f64,
        limit: f64,
        message: impl FnOnce() -> String,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        // a few kinds, looked up at every speed estimate: a short list, searched once a call
        let i = match self.alarm_active.iter().position(|(k, _)| *k == kind) {
            Some(i) => i,
            None => {
                self.alarm_active.push((kind, false));
                self.alarm_active.len() - 1
            }
        };
        let active = self.alarm_active[i].1;
        let on = value > limit;
        if on && !active {
            // the message is written only when the alarm is raised
            let message = message();
            tracing::warn!(kind, speed_rpm, "alarm: {message}");
            out.push((
                "/spinrig/alarms",
                ResultMessage::Alarm(pb::Alarm {
                    t_ns: self.t_ns(time_s),
                    kind: kind.into(),
                    time_s,
                    speed_rpm,
                    value,
                    limit,
                    message: message.clone(),
                }),
            ));
            let at = self.alarm_seqs.partition_point(|&q| q < seq);
            self.alarm_seqs.insert(at, seq);
            self.alarms.insert(
                at,
                AlarmReport {
                    kind,
                    time_s,
                    speed_rpm,
                    value,
                    limit,
                    message,
                },
            );
        }
        // raised above the limit, cleared only below ALARM_CLEAR of it (noise at the limit
        // raises an alarm once, not at every point)
        if on {
            self.alarm_active[i].1 = true;
        } else if value < ALARM_CLEAR * limit {
            self.alarm_active[i].1 = false;
        }
    }

    pub(super) fn publish_balance(
        &mut self,
        b: &BalanceReport,
        p: OrderPoint,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        out.push((
            "/spinrig/balance",
            ResultMessage::Balance(self.balance_message(b, p.time_s)),
        ));
        let s = (p.time_s, p.speed_rpm);
        let rated = self.model.rated_speed_rpm;
        let msg = || {
            format!(
                "residual unbalance G {:.1} mm/s is over the limit G {} ({} fit, misfit {:.0} %); \
                 the 1X would reach {:.2} at the rated {rated:.0} rpm: balance the rotor before \
                 going higher",
                b.balance_grade_mm_s,
                b.limit_mm_s,
                b.fit,
                b.fit_error_pct,
                b.predicted_one_x_at_max_speed,
            )
        };
        self.alarm(
            "balance_grade",
            s,
            b.balance_grade_mm_s,
            b.limit_mm_s,
            msg,
            out,
        );
    }

    pub(super) fn balance_message(&self, b: &BalanceReport, time_s: f64) -> pb::BalanceEstimate {
        // the corrections as they converge, where the rig config says how it is balanced
        let corrected = self.model.balancing.as_ref().and_then(|spec| {
            let (unbalance, std) = b.for_correction();
            let estimates: Vec<_> = unbalance
                .iter()
                .zip(std)
                .map(|(&u, &s)| crate::balance::PlaneEstimate::new(u, s))
                .collect();
            let basis = crate::balance::GradeBasis {
                rotor_mass_kg: self.model.rotor_mass_kg,
                max_speed_rad_s: self.model.rated_speed_rpm * crate::rig::RPM,
            };
            let positions: Vec<f64> = b.planes.iter().map(|q| q.position_mm).collect();
            crate::balance::corrections("model", &estimates, &positions, spec, basis).ok()
        });
        let planes = b
            .planes
            .iter()
            .enumerate()
            .map(|(i, q)| {
                let mut m = pb::PlaneUnbalance {
                    position_mm: q.position_mm,
                    amount_g_mm: q.amount_g_mm,
                    angle_deg: q.angle_deg,
                    ..Default::default()
                };
                if let Some(c) = corrected.as_ref().and_then(|c| c.planes.get(i)) {
                    m.amount_std_g_mm = c.amount_std_g_mm;
                    m.angle_std_deg = c.angle_std_deg;
                    m.correction = c.correction.into();
                    m.correction_mass_mg = c.correction_mass_mg;
                    m.correction_mass_std_mg = c.correction_mass_std_mg;
                    m.correction_angle_deg = c.correction_angle_deg;
                    m.correction_radius_mm = c.correction_radius_mm;
                }
                m
            })
            .collect();
        pb::BalanceEstimate {
            t_ns: self.t_ns(time_s),
            planes,
            balance_grade_mm_s: b.balance_grade_mm_s,
            limit_mm_s: b.limit_mm_s,
            predicted_one_x_at_max_speed: b.predicted_one_x_at_max_speed,
            fit_error_pct: b.fit_error_pct,
            residual_grade_mm_s: corrected.as_ref().map_or(0.0, |c| c.residual_grade_mm_s),
            target_grade_mm_s: corrected.as_ref().map_or(0.0, |c| c.target_grade_mm_s),
            meets_target: corrected.as_ref().is_some_and(|c| c.meets_target),
        }
    }

    /// Residual unbalance fitted to the 1X cut so far: two planes when the data tell them apart, else one
    /// static unbalance (the planes' design arrangement, scaled and turned).
    pub(super) fn check_message(&self, c: &CriticalCheck) -> pb::CriticalSpeedCheck {
        pb::CriticalSpeedCheck {
            t_ns: self.t_ns(c.time_s),
            sweep: c.sweep.into(),
            found: c.measured.is_some(),
            measured_rpm: c.measured.as_ref().map_or(0.0, |m| m.speed_rpm),
            predicted_rpm: c.predicted_rpm,
            campbell_rpm: c.campbell_rpm.unwrap_or(0.0),
            error_pct: c.error_pct.unwrap_or(0.0),
            amplification_factor: c
                .measured
                .as_ref()
                .and_then(|m| m.amplification_factor)
                .unwrap_or(0.0),
            phase_shift_deg: c
                .measured
                .as_ref()
                .and_then(|m| m.phase_shift_deg)
                .unwrap_or(0.0),
            tolerance_pct: c.tolerance_pct,
            passed: c.passed,
        }
    }
}
