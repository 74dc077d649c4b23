//! Validation of the acquisition and operation sections of a rig config (`acquisition`,
//! `operation`): every faulty field named, called from `RigConfig::problems`.

use super::Validator;
use super::acquisition::*;
use super::operation::*;
use crate::signal::ChannelRole;

/// Validation of the acquisition sections, called from `RigConfig::check`.
pub(crate) fn check(config: &super::RigConfig, v: &mut Validator) {
    let daq = &config.daq;
    v.within(
        "daq.sample_rate_hz",
        daq.sample_rate_hz,
        super::validate::LIMITS.sample_rate_hz,
    );
    if !(16..=1 << 20).contains(&daq.block_size) {
        v.add(
            "daq.block_size",
            format!("{} is outside 16 to 1048576 samples", daq.block_size),
        );
    }
    v.unique("channels", config.channels.iter().map(|c| c.name.as_str()));
    let fd = config.can.as_ref().is_some_and(|c| c.fd);
    let max_payload = if fd { 64 } else { 8 };
    let mut ids = std::collections::BTreeMap::new();
    for (i, c) in config.channels.iter().enumerate() {
        let f = format!("channels[{i}]");
        if !c
            .name
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-')
        {
            v.add(
                &format!("{f}.name"),
                format!("'{}' may hold only letters, digits, '_' and '-'", c.name),
            );
        }
        v.positive(&format!("{f}.range"), c.range);
        v.non_negative(&format!("{f}.noise_rms"), c.noise_rms);
        if !(1..=360).contains(&c.pulses_per_rev) {
            v.add(
                &format!("{f}.pulses_per_rev"),
                format!("{} is outside 1 to 360", c.pulses_per_rev),
            );
        }
        if let Some(can) = &c.can {
            if can.id > 0x1FFF_FFFF {
                v.add(
                    &format!("{f}.can.id"),
                    format!("{:#x} is above the 29-bit maximum", can.id),
                );
            }
            if let Some(other) = ids.insert(can.id, i) {
                v.add(
                    &format!("{f}.can.id"),
                    format!("{:#x} is also used by channels[{other}]", can.id),
                );
            }
            if can.samples_per_frame == 0 {
                v.add(&format!("{f}.can.samples_per_frame"), "must be at least 1");
            } else if can.payload_len() > max_payload {
                v.add(
                    &format!("{f}.can.samples_per_frame"),
                    format!(
                        "{} {} samples and the counter byte need {} bytes; a {} frame holds {max_payload}",
                        can.samples_per_frame,
                        format!("{:?}", can.format).to_lowercase(),
                        can.payload_len(),
                        if fd { "CAN FD" } else { "classic CAN" }
                    ),
                );
            }
            if !(can.scale.is_finite() && can.scale != 0.0) {
                v.add(
                    &format!("{f}.can.scale"),
                    format!("must be finite and non-zero, got {}", can.scale),
                );
            }
            if !can.offset.is_finite() {
                v.add(&format!("{f}.can.offset"), "must be finite");
            }
        }
    }
    let d = &config.daemon;
    v.positive("daemon.can_retry_s", d.can_retry_s);
    v.within(
        "daemon.max_analysis_lag_s",
        d.max_analysis_lag_s,
        super::validate::LIMITS.analysis_lag_s,
    );
    v.within(
        "daemon.live.display_rate_hz",
        d.live.display_rate_hz,
        super::validate::LIMITS.sample_rate_hz,
    );
    v.within(
        "daemon.live.display_block_s",
        d.live.display_block_s,
        super::validate::LIMITS.display_block_s,
    );
    if d.live.host.trim().is_empty() {
        v.add("daemon.live.host", "must not be empty");
    }
    v.positive("daemon.replay_speed", d.replay_speed);
    if d.source == DaemonSource::Replay && d.replay_file.is_none() {
        v.add(
            "daemon.replay_file",
            "required when daemon.source = \"replay\"",
        );
    }
    if d.source == DaemonSource::Can {
        if config.can.is_none() {
            v.add(
                "daemon.source",
                "'can' needs a [can] section naming the interface",
            );
        }
        if !config.channels.iter().any(|c| c.can.is_some()) {
            v.add(
                "daemon.source",
                "'can' needs at least one channel with a CAN layout (channels[].can)",
            );
        }
        if config.test.is_none() {
            v.add(
                "daemon.source",
                "'can' needs a [test] section saying which test runs",
            );
        }
    }
    if let Some(can) = &config.can
        && can.interface.trim().is_empty()
    {
        v.add("can.interface", "must not be empty");
    }
    let has_role = |r: ChannelRole| config.channels.iter().any(|c| c.role == r);
    if let Some(t) = &config.test {
        let point = |v: &mut Validator, field: &str, name: &Option<String>| match name {
            None => v.add(field, "required for a hammer test"),
            Some(n) if !config.measurement_points.iter().any(|p| &p.name == n) => {
                let known: Vec<&str> = config
                    .measurement_points
                    .iter()
                    .map(|p| p.name.as_str())
                    .collect();
                v.add(
                    field,
                    format!(
                        "unknown measurement point '{n}' (defined: {})",
                        known.join(", ")
                    ),
                );
            }
            Some(_) => {}
        };
        match t.kind {
            crate::session::TestKind::Hammer => {
                point(v, "test.excitation_point", &t.excitation_point);
                point(v, "test.response_point", &t.response_point);
                for (role, what) in [
                    (ChannelRole::Force, "force"),
                    (ChannelRole::Response, "response"),
                ] {
                    if !has_role(role) {
                        v.add(
                            "channels",
                            format!("a hammer test needs a channel with role = \"{what}\""),
                        );
                    }
                }
            }
            crate::session::TestKind::Runup => {
                if !config.is_supported() {
                    v.add("test.kind", "a run-up needs a supported rotor (supports)");
                }
                if !has_role(ChannelRole::Tacho) && !has_role(ChannelRole::Response) {
                    v.add("channels", "a run-up needs a tacho or a response channel");
                }
                if !config.rig.case_mass_kg.is_some_and(|m| m > 0.0) {
                    v.add(
                        "rig.case_mass_kg",
                        "required (positive) for a run-up: the case accelerometer sits on it",
                    );
                }
            }
        }
    }
    let h = &config.processing.hammer;
    let f = "processing.hammer";
    v.positive(&format!("{f}.trigger_level_n"), h.trigger_level_n);
    if !(64..=1 << 20).contains(&h.record_samples) {
        v.add(
            &format!("{f}.record_samples"),
            format!("{} is outside 64 to 1048576", h.record_samples),
        );
    }
    if h.pretrigger_samples >= h.record_samples / 2 {
        v.add(
            &format!("{f}.pretrigger_samples"),
            "must be less than half the record",
        );
    }
    v.positive(&format!("{f}.force_window_ms"), h.force_window_ms);
    v.positive(&format!("{f}.exponential_tau_s"), h.exponential_tau_s);
    range(v, &format!("{f}.band_hz"), h.band_hz);
    if h.band_hz[1] >= 0.5 * daq.sample_rate_hz {
        v.add(
            &format!("{f}.band_hz"),
            format!("{} Hz is above the Nyquist frequency", h.band_hz[1]),
        );
    }
    share(v, &format!("{f}.min_coherence"), h.min_coherence);
    range(v, &format!("{f}.force_limits_n"), h.force_limits_n);
    v.positive(&format!("{f}.tolerance_pct"), h.tolerance_pct);
    let r = &config.processing.runup;
    let f = "processing.runup";
    v.positive(&format!("{f}.waterfall_step_rpm"), r.waterfall_step_rpm);
    if let Some(t) = r.waterfall_step_s {
        v.positive(&format!("{f}.waterfall_step_s"), t);
    }
    if !(256..=1 << 18).contains(&r.waterfall_frame) {
        v.add(
            &format!("{f}.waterfall_frame"),
            format!("{} is outside 256 to 262144", r.waterfall_frame),
        );
    }
    v.positive(&format!("{f}.waterfall_max_hz"), r.waterfall_max_hz);
    if r.order_block_revs < 2 {
        v.add(&format!("{f}.order_block_revs"), "must be at least 2");
    }
    v.positive(&format!("{f}.order_max_block_s"), r.order_max_block_s);
    v.non_negative(&format!("{f}.min_phase_shift_deg"), r.min_phase_shift_deg);
    v.non_negative(&format!("{f}.burst_margin_pct"), r.burst_margin_pct);
    let d = &config.diagnosis;
    let f = "diagnosis";
    v.positive(&format!("{f}.frequency_floor_pct"), d.frequency_floor_pct);
    v.positive(&format!("{f}.branch_floor_pct"), d.branch_floor_pct);
    v.positive(&format!("{f}.level_floor_pct"), d.level_floor_pct);
    v.positive(&format!("{f}.frf_floor_db"), d.frf_floor_db);
    let [lo, hi] = d.free_free_damping_ratio_prior;
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo < hi && hi < 1.0) {
        v.add(
            &format!("{f}.free_free_damping_ratio_prior"),
            format!("[{lo}, {hi}] is no range within (0, 1)"),
        );
    }
    let a = &config.acceptance;
    let f = "acceptance";
    v.positive(
        &format!("{f}.critical_speed_tolerance_pct"),
        a.critical_speed_tolerance_pct,
    );
    v.non_negative(
        &format!("{f}.min_separation_margin_pct"),
        a.min_separation_margin_pct,
    );
    v.positive(&format!("{f}.max_one_x"), a.max_one_x);
    v.positive(
        &format!("{f}.max_balance_grade_mm_s"),
        a.max_balance_grade_mm_s,
    );
    if let Some(sim) = &config.simulator {
        if let Some(h) = &sim.hammer {
            let f = "simulator.hammer";
            if !(0.05..=5.0).contains(&h.pulse_ms) {
                v.add(
                    &format!("{f}.pulse_ms"),
                    format!("{} ms is outside 0.05 to 5 ms", h.pulse_ms),
                );
            }
            for (i, &z) in h.modal_damping_ratios.iter().enumerate() {
                if !(z.is_finite() && z > 0.0 && z < 0.5) {
                    v.add(
                        &format!("{f}.modal_damping_ratios[{i}]"),
                        format!("{z} is outside (0, 0.5)"),
                    );
                }
            }
            if h.hits == 0 || h.hits > 10_000 {
                v.add(
                    &format!("{f}.hits"),
                    format!("{} is outside 1 to 10000", h.hits),
                );
            }
            range(v, &format!("{f}.spacing_s"), h.spacing_s);
            range(v, &format!("{f}.peak_force_n"), h.peak_force_n);
            if h.spacing_s[0] * 1e3 < 4.0 * h.pulse_ms {
                v.add(
                    &format!("{f}.spacing_s"),
                    "hits must be further apart than the pulse",
                );
            }
            let (_, most_s, _) = super::validate::LIMITS.session_s;
            let total_s = h.hits as f64 * h.spacing_s[1];
            if total_s > most_s {
                v.add(
                    &format!("{f}.hits"),
                    format!(
                        "{} hits up to spacing_s[1] = {} s apart last {total_s:.0} s, over the {most_s} s a session may",
                        h.hits, h.spacing_s[1]
                    ),
                );
            }
            share(v, &format!("{f}.double_hit_rate"), h.double_hit_rate);
            share(v, &format!("{f}.overload_rate"), h.overload_rate);
        }
        if let Some(r) = &sim.runup {
            let f = "simulator.runup";
            if r.profile.is_empty() {
                v.add(&format!("{f}.profile"), "needs at least one step");
            }
            let max_rpm = config.rig.max_speed_rpm.unwrap_or(f64::INFINITY);
            v.non_negative(&format!("{f}.start_rpm"), r.start_rpm);
            // each ramp and the whole simulated session are bounded: their length sets the work
            let (_, most_s, _) = super::validate::LIMITS.session_s;
            let (mut total_s, mut previous) = (0.0, r.start_rpm);
            for (i, s) in r.profile.iter().enumerate() {
                let g = format!("{f}.profile[{i}]");
                match s {
                    ProfileStep::Ramp {
                        ramp_to_rpm,
                        rate_rad_s2,
                    } => {
                        v.non_negative(&format!("{g}.ramp_to_rpm"), *ramp_to_rpm);
                        if *ramp_to_rpm > max_rpm {
                            v.add(
                                &format!("{g}.ramp_to_rpm"),
                                format!("{ramp_to_rpm} rpm is above rig.max_speed_rpm ({max_rpm})"),
                            );
                        }
                        v.positive(&format!("{g}.rate_rad_s2"), *rate_rad_s2);
                        let ramp_s = (ramp_to_rpm - previous).abs() * std::f64::consts::PI
                            / 30.0
                            / rate_rad_s2;
                        if *rate_rad_s2 > 0.0 && ramp_s > most_s {
                            v.add(
                                &format!("{g}.rate_rad_s2"),
                                format!(
                                    "the ramp from {previous} to {ramp_to_rpm} rpm at {rate_rad_s2} rad/s2 lasts {ramp_s:.0} s, over the {most_s} s a session may"
                                ),
                            );
                        }
                        total_s += ramp_s;
                        previous = *ramp_to_rpm;
                    }
                    ProfileStep::Hold { hold_s } => {
                        v.within(
                            &format!("{g}.hold_s"),
                            *hold_s,
                            super::validate::LIMITS.hold_s,
                        );
                        total_s += hold_s;
                    }
                }
            }
            if total_s.is_nan() || total_s > most_s {
                v.add(
                    &format!("{f}.profile"),
                    format!("the profile lasts {total_s:.0} s, over the {most_s} s a session may"),
                );
            }
            v.positive(&format!("{f}.tacho_rise_time_us"), r.tacho_rise_time_us);
            if !(r.tacho_duty > 0.0 && r.tacho_duty < 1.0) {
                v.add(
                    &format!("{f}.tacho_duty"),
                    format!("{} is outside (0, 1)", r.tacho_duty),
                );
            }
            v.non_negative(&format!("{f}.tacho_dropouts_per_s"), r.tacho_dropouts_per_s);
            v.positive(&format!("{f}.tacho_dropout_s"), r.tacho_dropout_s);
            v.non_negative(&format!("{f}.tacho_glitches_per_s"), r.tacho_glitches_per_s);
            v.non_negative(
                &format!("{f}.two_x_unbalance_ratio"),
                r.two_x_unbalance_ratio,
            );
            v.non_negative(&format!("{f}.broadband_force_n"), r.broadband_force_n);
        }
    }
}

fn range(v: &mut Validator, field: &str, r: [f64; 2]) {
    if !(r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[0] <= r[1]) {
        v.add(
            field,
            format!("[{}, {}] must be positive and ascending", r[0], r[1]),
        );
    }
}

fn share(v: &mut Validator, field: &str, x: f64) {
    if !(0.0..=1.0).contains(&x) {
        v.add(field, format!("{x} is outside 0 to 1"));
    }
}
