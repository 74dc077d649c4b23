//! The set-up of a run-up's streaming analysis from the rig config and its model: the speed
//! monitor, the order trackers, the waterfall, the criticals' triggers, the strides.

use super::*;

impl RunupAnalysis {
    pub(super) fn with_model(config: &RigConfig, model: RunupModel) -> Result<Self, AnalysisError> {
        let response = config.channel(ChannelRole::Response).ok_or_else(|| {
            AnalysisError::Config("the rig config has no channel with role = \"response\"".into())
        })?;
        let tacho = config.channel(ChannelRole::Tacho);
        let ppr = tacho.map_or(1, |c| c.pulses_per_rev);
        let p = &config.processing.runup;
        let fs = config.daq.sample_rate_hz;
        let design = model.curve(&model.design_unbalance, model.rated_speed_rpm);
        let critical = critical_settings(p);
        let triggers = find_peaks(
            &design,
            &CriticalSettings {
                smooth: 0,
                ..critical.clone()
            },
        )
        .into_iter()
        .filter(|k| k.critical)
        .map(|k| {
            let lower = k.half_power_rpm[0].unwrap_or(0.9 * k.speed_rpm);
            (
                k.speed_rpm,
                k.speed_rpm + 1.5 * (k.speed_rpm - lower),
                false,
            )
        })
        .collect();
        let orders = || {
            OrderTracker::new(
                OrderSettings {
                    orders: vec![1, 2],
                    block_revs: p.order_block_revs,
                    max_block_s: p.order_max_block_s,
                    min_block_revs: 2,
                },
                fs,
                ppr,
            )
        };
        let waterfall = || {
            Waterfall::new(
                WaterfallSettings {
                    step: match p.waterfall_step_s {
                        Some(s) => WaterfallStep::TimeS(s),
                        None => WaterfallStep::SpeedRpm(p.waterfall_step_rpm),
                    },
                    frame: p.waterfall_frame,
                    max_freq_hz: p.waterfall_max_hz.min(0.5 * fs),
                },
                fs,
            )
        };
        let secondary = config
            .channels
            .iter()
            .filter(|c| c.role == ChannelRole::Response && c.name != response.name)
            .map(|c| SecondaryChannel {
                name: c.name.clone(),
                orders: orders(),
                waterfall: waterfall(),
                one_x: Vec::new(),
                two_x: Vec::new(),
                one_x_stride: Stride::default(),
                two_x_stride: Stride::default(),
                rows: 0,
            })
            .collect();
        Ok(Self {
            speed: SpeedMonitor::new(
                tacho.map(|c| c.name.as_str()),
                Some(&response.name),
                fs,
                ppr,
            ),
            orders: orders(),
            waterfall: waterfall(),
            secondary,
            model,
            acceptance: config.acceptance.clone(),
            burst_margin_pct: p.burst_margin_pct,
            critical,
            tacho_channel: tacho.map(|c| c.name.clone()),
            response_channel: response.name.clone(),
            one_x: Vec::new(),
            two_x: Vec::new(),
            rows: Vec::new(),
            summary: SpeedSummary::default(),
            current: None,
            max_point: None,
            alarm_active: Vec::new(),
            alarms: Vec::new(),
            alarm_seqs: Vec::new(),
            alarm_calls: 0,
            deferred_separation: Vec::new(),
            failed: None,
            triggers,
            online: Vec::new(),
            epoch_ns: None,
            last_speed_pub_s: f64::NEG_INFINITY,
            last_trace_s: f64::NEG_INFINITY,
            max_one_x: 0.0,
            vibration_cut: false,
            one_x_units: Vec::new(),
            one_x_stride: Stride::default(),
            two_x_stride: Stride::default(),
            trace_stride: Stride::default(),
            scratch_speeds: Vec::new(),
            scratch_events: Vec::new(),
            scratch_edges: Vec::new(),
            scratch_orders: Vec::new(),
        })
    }
}
