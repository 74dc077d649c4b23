//! Spin-up analysis: speed (tacho, or the response's 1X line when the tacho is missing), the
//! waterfall map and the 1X/2X order cuts of the response channel, the measured critical
//! speeds held against the same quantity predicted by the embedded model, the residual
//! unbalance fitted from the 1X cut, and the alarms; fed block by block, the same live and
//! offline, publishing results as it goes.
//!
//! The prediction of "the same quantity": the 1X case acceleration (mount force over the case
//! mass) per unit unbalance in each configured plane, from the supported model. The response is
//! linear in unbalance, so the measured 1X cut is fitted by complex least squares to these unit
//! responses (one static unbalance until the data tell the two planes apart), which gives the residual unbalance and balance grade, and the predicted
//! 1X curve whose peaks are the predicted critical speeds. The Campbell crossings are reported
//! beside them.

use super::{AnalysisError, ResultMessage};
use crate::config::{AcceptanceSection, RigConfig};
use crate::dsp::critical::{CriticalSettings, find_peaks};
use crate::dsp::orders::{OrderPoint, OrderSettings, OrderTracker};
use crate::dsp::speed::SpeedMonitor;
use crate::dsp::tacho::{SpeedEstimate, SpeedSource, TachoEdge, TachoEvent};
use crate::dsp::waterfall::{Waterfall, WaterfallRow, WaterfallSettings, WaterfallStep, row_peaks};
use crate::fem::eigen::C64;
use crate::proto as pb;
use crate::rig::RigModel;
use crate::signal::ChannelRole;

mod messages;
mod model;
mod repredict;
mod results;
mod setup;

pub use model::RunupModel;
use model::{Cut, GRID_STEP_RPM, Limits, balance_of, checks, critical_settings, measured_peaks};
pub use results::{
    AlarmReport, BalanceReport, ChannelOrders, CriticalCheck, PlaneReport, RunupPrediction,
    RunupResults, SpeedSummary, SweepPeak,
};

/// An alarm raised over its limit clears below this share of it.
const ALARM_CLEAR: f64 = 0.9;
/// Speed estimates published at most this often (data time).
const SPEED_PUBLISH_S: f64 = 0.01;
/// Speed trace kept for the report: one estimate per this much data time.
const TRACE_STEP_S: f64 = 0.1;
/// Waterfall rows kept for the report and the plots (the oldest are dropped beyond).
const MAX_ROWS: usize = 4000;
/// Order points kept per order and channel; past it every other point is dropped, so a
/// daemon left at speed for hours stays bounded (65 536 points are 18 min at 60 krpm in
/// 16-revolution blocks; the cut keeps its whole speed range at half the density).
const MAX_ORDER_POINTS: usize = 1 << 16;

/// A waterfall row's peaks off the orders, Hz, as the report lists them: the power smoothed
/// over 60 Hz, highest within 400 Hz, at least 10 times the row's median, above 200 Hz.
fn waterfall_peaks(row: &WaterfallRow) -> Vec<f64> {
    row_peaks(row, 60.0, 400.0, 10.0, 200.0)
}

/// Keeps every other element of `v` once it holds more than `cap`.
fn thin<T>(v: &mut Vec<T>, cap: usize) -> bool {
    if v.len() <= cap {
        return false;
    }
    let mut i = 0;
    v.retain(|_| {
        i += 1;
        i % 2 == 1
    });
    true
}

/// Which new points a bounded series keeps: all at first, every other one after the series
/// was thinned once, every fourth after twice..., so the kept points stay evenly spaced.
#[derive(Clone, Copy, Debug)]
struct Stride {
    every: u64,
    seen: u64,
}

impl Default for Stride {
    fn default() -> Self {
        Self { every: 1, seen: 0 }
    }
}

impl Stride {
    fn keep(&mut self) -> bool {
        let keep = self.seen.is_multiple_of(self.every);
        self.seen += 1;
        keep
    }

    /// Pushes `x` to `v` if it is kept, and thins `v` past `cap`; true when it thinned.
    fn push<T>(&mut self, v: &mut Vec<T>, x: T, cap: usize) -> bool {
        if !self.keep() {
            return false;
        }
        v.push(x);
        let thinned = thin(v, cap);
        if thinned {
            self.every *= 2;
        }
        thinned
    }
}
/// Humps a waterfall branch holds at least: a fifth of the rows, and 8.
fn branch_min_points(r: &RunupResults) -> usize {
    (r.waterfall_rows / 5).max(8)
}

/// Orders and waterfall of a further response channel (a second accelerometer): published and
/// reported, while the critical speeds, unbalance and alarms come from the first one.
struct SecondaryChannel {
    name: String,
    orders: OrderTracker,
    waterfall: Waterfall,
    one_x: Vec<OrderPoint>,
    two_x: Vec<OrderPoint>,
    one_x_stride: Stride,
    two_x_stride: Stride,
    rows: usize,
}

pub struct RunupAnalysis {
    model: RunupModel,
    secondary: Vec<SecondaryChannel>,
    acceptance: AcceptanceSection,
    burst_margin_pct: f64,
    critical: CriticalSettings,
    tacho_channel: Option<String>,
    response_channel: String,
    speed: SpeedMonitor,
    orders: OrderTracker,
    waterfall: Waterfall,
    one_x: Vec<OrderPoint>,
    two_x: Vec<OrderPoint>,
    /// The kept rows, each with its peaks (`waterfall_peaks`), found as the row came: the
    /// report lists them all.
    rows: Vec<(WaterfallRow, Vec<f64>)>,
    summary: SpeedSummary,
    current: Option<SpeedEstimate>,
    max_point: Option<(f64, f64)>,
    /// Per alarm kind, whether it is raised.
    alarm_active: Vec<(&'static str, bool)>,
    alarms: Vec<AlarmReport>,
    /// Each alarm's place in the order of the alarm checks (`alarm_at`).
    alarm_seqs: Vec<u64>,
    alarm_calls: u64,
    /// While the model's Campbell predictions are being made (`RunupModel::beside`), the
    /// separation-margin checks wait: (place, time s, speed rpm).
    deferred_separation: Vec<(u64, f64, f64)>,
    /// Why the Campbell predictions could not be made (the analysis is then given up).
    failed: Option<AnalysisError>,
    /// Predicted peaks (design unbalance) that trigger the online checks, and whether done.
    triggers: Vec<(f64, f64, bool)>,
    online: Vec<CriticalCheck>,
    epoch_ns: Option<i128>,
    last_speed_pub_s: f64,
    last_trace_s: f64,
    max_one_x: f64,
    /// The 1X cut comes from the response's 1X line (no tacho): amplitude only.
    vibration_cut: bool,
    /// The model's unit unbalance responses at each point of `one_x`, and the point as a
    /// complex amplitude (the online balance fit reads both at every waterfall row).
    one_x_units: Vec<(Vec<C64>, C64)>,
    one_x_stride: Stride,
    two_x_stride: Stride,
    trace_stride: Stride,
    scratch_speeds: Vec<SpeedEstimate>,
    scratch_events: Vec<TachoEvent>,
    scratch_edges: Vec<TachoEdge>,
    scratch_orders: Vec<OrderPoint>,
}

impl RunupAnalysis {
    /// Sets up from the rig's model (and its config).
    pub fn new(rig: &RigModel) -> Result<Self, AnalysisError> {
        Self::with_model(&rig.config, RunupModel::new(rig)?)
    }

    /// `new`, with the Campbell sweep made on a thread of its own while the analysis begins
    /// (`RunupModel::beside`). The results are the same: what needs the sweep waits for it,
    /// and the alarms it raises late are listed where they would have stood. The messages it
    /// completes late come late, so a recorder or live view wants `new`.
    pub fn beside(rig: &std::sync::Arc<RigModel>) -> Result<Self, AnalysisError> {
        Self::with_model(&rig.config, RunupModel::beside(rig)?)
    }

    /// Why the analysis cannot go on (its Campbell predictions failed), once.
    pub fn take_failure(&mut self) -> Option<AnalysisError> {
        self.failed.take()
    }

    /// The Campbell predictions taken in (`wait`: waiting for them if need be), the online
    /// checks made before them given their Campbell crossing, the separation checks that
    /// waited for them made.
    fn settle_criticals(&mut self, wait: bool, out: &mut Vec<(&'static str, ResultMessage)>) {
        if !self.model.criticals_pending() || !(wait || self.model.criticals_done()) {
            return;
        }
        if let Err(e) = self.model.settle_criticals() {
            self.failed = Some(e);
            return;
        }
        for i in 0..self.online.len() {
            let rpm = self.online[i].predicted_rpm;
            self.online[i].campbell_rpm = self.model.campbell_near(rpm);
        }
        for (seq, time_s, speed_rpm) in std::mem::take(&mut self.deferred_separation) {
            self.separation_check(seq, (time_s, speed_rpm), out);
        }
    }

    /// The speed held against the first flexural critical's separation margin.
    fn separation_check(
        &mut self,
        seq: u64,
        s: (f64, f64),
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        if let Some(flex) = self.model.criticals.first_flexural_rpm {
            let margin = self.acceptance.min_separation_margin_pct;
            let limit = flex / (1.0 + margin / 100.0);
            let speed_rpm = s.1;
            let msg = move || {
                format!(
                    "speed {speed_rpm:.0} rpm is inside the {margin} % separation margin of the \
                     first flexural critical ({flex:.0} rpm)"
                )
            };
            self.alarm_at(seq, "separation_margin", s, speed_rpm, limit, msg, out);
        }
    }

    /// The same session at `config`'s sample rate (the recording's): new processors, the
    /// model kept (it does not depend on the rate).
    pub fn resample(&mut self, config: &RigConfig) -> Result<(), AnalysisError> {
        let model = std::mem::take(&mut self.model);
        *self = Self::with_model(config, model)?;
        Ok(())
    }

    fn t_ns(&self, time_s: f64) -> u64 {
        let e = self.epoch_ns.unwrap_or(0);
        (e + (time_s * 1e9) as i128).max(0) as u64
    }

    /// Feeds a block of any channel; the results it completed go to `out` as topic messages.
    pub fn push(
        &mut self,
        block: &crate::proto::SampleBlock,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        self.settle_criticals(false, out);
        let is_tacho = self.tacho_channel.as_deref() == Some(block.channel.as_str());
        let is_response = block.channel == self.response_channel;
        if !is_tacho && !is_response {
            if let Some(i) = self.secondary.iter().position(|c| c.name == block.channel) {
                self.push_secondary(i, block, out);
            }
            return;
        }
        if self.epoch_ns.is_none() && block.sample_rate_hz > 0.0 {
            let offset = (block.first_sample as f64 / block.sample_rate_hz * 1e9) as i128;
            self.epoch_ns = Some(i128::from(block.t0_ns) - offset);
        }
        let mut speeds = std::mem::take(&mut self.scratch_speeds);
        let mut events = std::mem::take(&mut self.scratch_events);
        self.speed.push(block, &mut speeds, &mut events);
        for e in events.drain(..) {
            match e {
                TachoEvent::Glitch { .. } => self.summary.tacho_glitches += 1,
                TachoEvent::Dropout { .. } => self.summary.tacho_dropouts += 1,
            }
        }
        for s in speeds.drain(..) {
            self.on_speed(s, out);
        }
        self.scratch_speeds = speeds;
        self.scratch_events = events;
        let mut orders = std::mem::take(&mut self.scratch_orders);
        if is_tacho {
            let mut edges = std::mem::take(&mut self.scratch_edges);
            edges.extend(self.speed.drain_edges());
            self.orders.push_edges(&edges, &mut orders);
            for i in 0..self.secondary.len() {
                let mut points = Vec::new();
                self.secondary[i].orders.push_edges(&edges, &mut points);
                self.secondary_points(i, points, out);
            }
            edges.clear();
            self.scratch_edges = edges;
        } else {
            self.orders
                .push_samples(block.first_sample, &block.samples, &mut orders);
            let speed = self.current.map(|s| s.speed_rpm);
            if let Some(row) = self
                .waterfall
                .push(block.first_sample, &block.samples, speed)
            {
                self.on_row(row, out);
            }
        }
        for p in orders.drain(..) {
            self.on_order(p, out);
        }
        self.scratch_orders = orders;
    }

    fn push_secondary(
        &mut self,
        i: usize,
        block: &crate::proto::SampleBlock,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        let mut points = Vec::new();
        let speed = self.current.map(|s| s.speed_rpm);
        let c = &mut self.secondary[i];
        c.orders
            .push_samples(block.first_sample, &block.samples, &mut points);
        if let Some(row) = c.waterfall.push(block.first_sample, &block.samples, speed) {
            c.rows += 1;
            let t_ns = self.t_ns(row.time_s);
            out.push((
                "/spinrig/waterfall",
                ResultMessage::Waterfall(pb::WaterfallRow {
                    t_ns,
                    channel: self.secondary[i].name.clone(),
                    time_s: row.time_s,
                    speed_rpm: row.speed_rpm,
                    freq_step_hz: row.freq_step_hz,
                    amplitude: row.amplitude,
                }),
            ));
        }
        self.secondary_points(i, points, out);
    }

    fn secondary_points(
        &mut self,
        i: usize,
        points: Vec<OrderPoint>,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        for p in points {
            out.push((
                "/spinrig/orders",
                self.order_message(&self.secondary[i].name, &p),
            ));
            let c = &mut self.secondary[i];
            if p.order == 1 {
                c.one_x_stride.push(&mut c.one_x, p, MAX_ORDER_POINTS);
            } else {
                c.two_x_stride.push(&mut c.two_x, p, MAX_ORDER_POINTS);
            }
        }
    }

    fn on_speed(&mut self, s: SpeedEstimate, out: &mut Vec<(&'static str, ResultMessage)>) {
        let source = match s.source {
            SpeedSource::Tacho => "tacho",
            SpeedSource::Vibration => "vibration",
        };
        *self.summary.estimates.entry(source).or_insert(0) += 1;
        self.summary.max_speed_rpm = self.summary.max_speed_rpm.max(s.speed_rpm);
        self.current = Some(s);
        if let Some(amplitude) = s.line_amplitude
            && (self.one_x.is_empty() || self.vibration_cut)
        {
            // no tacho cut: the 1X line's amplitude makes the cut (no phase)
            self.vibration_cut = true;
            let p = OrderPoint {
                order: 1,
                time_s: s.time_s,
                speed_rpm: s.speed_rpm,
                amplitude,
                phase_deg: f64::NAN,
            };
            out.push((
                "/spinrig/orders",
                self.order_message(&self.response_channel, &p),
            ));
            self.on_one_x(p, out);
        }
        if s.time_s - self.last_trace_s >= TRACE_STEP_S {
            self.last_trace_s = s.time_s;
            self.trace_stride
                .push(&mut self.summary.trace, s, MAX_ORDER_POINTS);
        }
        if s.time_s - self.last_speed_pub_s >= SPEED_PUBLISH_S {
            self.last_speed_pub_s = s.time_s;
            out.push((
                "/spinrig/speed",
                ResultMessage::Speed(pb::Speed {
                    t_ns: self.t_ns(s.time_s),
                    time_s: s.time_s,
                    speed_rpm: s.speed_rpm,
                    source: source.into(),
                    std_rpm: s.std_rpm.unwrap_or(0.0),
                }),
            ));
        }
        if let Some(burst) = self.model.burst_rpm {
            let margin = self.burst_margin_pct;
            let limit = burst * (1.0 - margin / 100.0);
            let msg = move || {
                format!(
                    "speed {:.0} rpm is within {margin} % of the burst speed {burst:.0} rpm",
                    s.speed_rpm
                )
            };
            self.alarm(
                "burst_limit",
                (s.time_s, s.speed_rpm),
                s.speed_rpm,
                limit,
                msg,
                out,
            );
        }
        let seq = self.next_alarm_seq();
        match self.model.criticals_pending() {
            false => self.separation_check(seq, (s.time_s, s.speed_rpm), out),
            true => self.deferred_separation.push((seq, s.time_s, s.speed_rpm)),
        }
    }

    fn on_order(&mut self, p: OrderPoint, out: &mut Vec<(&'static str, ResultMessage)>) {
        out.push((
            "/spinrig/orders",
            self.order_message(&self.response_channel, &p),
        ));
        if p.order == 2 {
            self.two_x_stride.push(&mut self.two_x, p, MAX_ORDER_POINTS);
            return;
        }
        if self.vibration_cut {
            // the tacho has come: its cut, with phase, replaces the one from the 1X line
            self.vibration_cut = false;
            self.one_x.clear();
            self.one_x_units.clear();
            self.max_point = None;
            self.max_one_x = 0.0;
        }
        self.on_one_x(p, out);
    }

    /// A 1X point from the tacho's order tracking or, without a tacho, from the 1X line.
    fn on_one_x(&mut self, p: OrderPoint, out: &mut Vec<(&'static str, ResultMessage)>) {
        if self.one_x_stride.keep() {
            self.one_x.push(p);
            self.one_x_units
                .push((self.model.unit_at(p.speed_rpm), p.complex()));
            if thin(&mut self.one_x, MAX_ORDER_POINTS) {
                thin(&mut self.one_x_units, MAX_ORDER_POINTS);
                self.one_x_stride.every *= 2;
                tracing::info!(
                    kept = self.one_x.len(),
                    every = self.one_x_stride.every,
                    "1X cut thinned to keep memory bounded"
                );
            }
        }
        if self.max_point.is_none_or(|(_, v)| p.speed_rpm > v) {
            self.max_point = Some((p.time_s, p.speed_rpm));
        }
        self.max_one_x = self.max_one_x.max(p.amplitude);
        let s = (p.time_s, p.speed_rpm);
        let limit = self.acceptance.max_one_x;
        let channel = self.response_channel.clone();
        let msg = move || {
            format!(
                "1X of {channel} is {:.3} at {:.0} rpm, over the limit {limit}",
                p.amplitude, p.speed_rpm
            )
        };
        self.alarm("vibration", s, p.amplitude, limit, msg, out);
        // online: the run has passed a predicted critical
        for i in 0..self.triggers.len() {
            let (_, past, done) = self.triggers[i];
            if done || p.speed_rpm < past {
                continue;
            }
            self.triggers[i].2 = true;
            let balance = self.balance();
            let limits = self.limits();
            let measured = measured_peaks(limits.critical, self.vibration_cut, &self.one_x);
            let checks = checks(
                &self.model,
                &limits,
                "run-up",
                (&self.one_x, &measured),
                balance.as_ref(),
                p.time_s,
            );
            let trigger = self.triggers[i].0;
            if let Some(c) = checks.into_iter().min_by(|a, b| {
                (a.predicted_rpm - trigger)
                    .abs()
                    .total_cmp(&(b.predicted_rpm - trigger).abs())
            }) {
                out.push((
                    "/spinrig/critical_speeds",
                    ResultMessage::Critical(self.check_message(&c)),
                ));
                tracing::info!(
                    predicted_rpm = c.predicted_rpm,
                    measured_rpm = c.measured.as_ref().map(|m| m.speed_rpm),
                    passed = c.passed,
                    "critical speed passed"
                );
                self.online.push(c);
            }
            if let Some(b) = balance {
                self.publish_balance(&b, p, out);
            }
        }
    }

    fn on_row(&mut self, row: WaterfallRow, out: &mut Vec<(&'static str, ResultMessage)>) {
        out.push((
            "/spinrig/waterfall",
            ResultMessage::Waterfall(pb::WaterfallRow {
                t_ns: self.t_ns(row.time_s),
                channel: self.response_channel.clone(),
                time_s: row.time_s,
                speed_rpm: row.speed_rpm,
                freq_step_hz: row.freq_step_hz,
                amplitude: row.amplitude.clone(),
            }),
        ));
        if self.rows.len() == MAX_ROWS {
            self.rows.remove(0);
        }
        let peaks_hz = waterfall_peaks(&row);
        self.rows.push((row, peaks_hz));
        // the balance estimate at every row, once the 1X is well above zero speed
        let first_trigger = self.triggers.first().map_or(f64::INFINITY, |t| t.0);
        if let Some(p) = self.one_x.last().copied()
            && p.speed_rpm > 0.3 * first_trigger
            && let Some(b) = self.balance()
        {
            self.publish_balance(&b, p, out);
        }
    }

    /// The 1X cut and what goes with it, as the results are computed from it.
    fn cut(&self) -> Cut<'_> {
        Cut {
            one_x: &self.one_x,
            units: &self.one_x_units,
            vibration: self.vibration_cut,
            max_point: self.max_point,
        }
    }

    fn limits(&self) -> Limits<'_> {
        Limits {
            critical: &self.critical,
            acceptance: &self.acceptance,
        }
    }

    fn balance(&self) -> Option<BalanceReport> {
        balance_of(&self.model, &self.cut(), self.limits().acceptance)
    }

    pub fn results(&self) -> RunupResults {
        let measured = RunupResults {
            response_channel: self.response_channel.clone(),
            one_x_source: if self.vibration_cut {
                "vibration"
            } else {
                "tacho"
            },
            speed: self.summary.clone(),
            order_1x: self.one_x.clone(),
            order_2x: self.two_x.clone(),
            waterfall_rows: self.rows.len(),
            waterfall_peaks: self
                .rows
                .iter()
                .flat_map(|(row, peaks)| peaks.iter().map(|&f| (row.speed_rpm, f)))
                .collect(),
            waterfall_freq_step_hz: self.waterfall.freq_step_hz(),
            online_critical_speeds: self.online.clone(),
            max_one_x: self.max_one_x,
            max_one_x_limit: self.acceptance.max_one_x,
            alarms: self.alarms.clone(),
            other_channels: self
                .secondary
                .iter()
                .map(|c| ChannelOrders {
                    channel: c.name.clone(),
                    order_1x: c.one_x.clone(),
                    order_2x: c.two_x.clone(),
                    waterfall_rows: c.rows,
                    max_one_x: c.one_x.iter().map(|p| p.amplitude).fold(0.0, f64::max),
                })
                .collect(),
            acceptance: self.acceptance.clone(),
            waterfall: self.rows.iter().map(|(row, _)| row.clone()).collect(),
            ..RunupResults::default()
        };
        self.model.held(&self.limits(), &self.cut(), measured)
    }

    /// The final results, and the end-of-session messages (critical speed checks, balance).
    pub fn finish(
        &mut self,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) -> Result<RunupResults, AnalysisError> {
        self.settle_criticals(true, out);
        if let Some(e) = self.failed.take() {
            return Err(e);
        }
        let r = self.results();
        let end_s = self.one_x.last().map_or(0.0, |p| p.time_s);
        for c in &r.critical_speeds {
            out.push((
                "/spinrig/critical_speeds",
                ResultMessage::Critical(self.check_message(c)),
            ));
        }
        if let Some(b) = &r.balance {
            out.push((
                "/spinrig/balance",
                ResultMessage::Balance(self.balance_message(b, end_s)),
            ));
        }
        Ok(r)
    }
}

#[cfg(test)]
mod thin_tests {
    #[test]
    fn a_bounded_series_stays_under_its_cap_evenly_spaced() {
        let (mut v, mut stride) = (Vec::new(), super::Stride::default());
        for x in 0..1000u32 {
            stride.push(&mut v, x, 64);
        }
        assert!(v.len() <= 64 + 1, "{}", v.len());
        // points 0, 16, 32... (the stride doubled four times: 1000 points into 64)
        let steps: Vec<u32> = v.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(steps.iter().all(|&d| d == steps[0]), "{steps:?}");
        assert_eq!(steps[0], 16);
    }
}

#[cfg(test)]
mod beside_tests {
    use super::*;
    use crate::proto::SampleBlock;

    /// A short run-up whose acceptance limits raise every kind of alarm early: the separation
    /// margin's among the others, while the Campbell predictions may still be coming.
    fn session() -> (RigModel, Vec<SampleBlock>) {
        let path = std::path::Path::new("etc-prototype.toml");
        let overrides = [
            "simulator.runup.profile=[{ramp_to_rpm=50000.0,rate_rad_s2=628.0},{hold_s=0.2}]",
            "acceptance.min_separation_margin_pct=3000.0",
            "acceptance.max_one_x=0.05",
            "acceptance.max_balance_grade_mm_s=0.5",
        ]
        .map(String::from);
        let text = crate::config::apply_overrides(crate::config::DEFAULT_CONFIG, path, &overrides)
            .unwrap();
        let config = RigConfig::parse(&text, path).unwrap();
        let sim = crate::source::sim::Simulation::new(&config, &text, &Default::default()).unwrap();
        let blocks = sim.collect();
        (RigModel::build(&config).unwrap(), blocks)
    }

    /// The session analysed with the Campbell predictions held back until block `release`
    /// (`None`: until the end), as if their thread were that slow.
    fn held_back(rig: &RigModel, blocks: &[SampleBlock], release: Option<usize>) -> RunupResults {
        let mut model = RunupModel::new(rig).unwrap();
        let criticals = std::mem::take(&mut model.criticals);
        let (gate, wait) = std::sync::mpsc::channel::<()>();
        model.pending = Some(std::thread::spawn(move || {
            let _ = wait.recv();
            Ok(criticals)
        }));
        let mut a = RunupAnalysis::with_model(&rig.config, model).unwrap();
        let mut gate = Some(gate);
        let mut out = Vec::new();
        for (i, b) in blocks.iter().enumerate() {
            if Some(i) == release {
                // the thread ends soon after: the analysis takes the predictions in as it goes
                drop(gate.take());
                while !a.model.criticals_done() {
                    std::thread::yield_now();
                }
            }
            a.push(b, &mut out);
            out.clear();
        }
        drop(gate);
        a.finish(&mut out).unwrap()
    }

    #[test]
    fn predictions_that_fail_beside_the_analysis_end_it_with_their_message() {
        let (rig, blocks) = session();
        let mut model = RunupModel::new(&rig).unwrap();
        model.pending = Some(std::thread::spawn(|| {
            Err(AnalysisError::Config("the sweep failed here".into()))
        }));
        let mut a = RunupAnalysis::with_model(&rig.config, model).unwrap();
        let mut out = Vec::new();
        // taken in as the blocks come, once its thread is done: the failure is given once
        while !a.model.criticals_done() {
            std::thread::yield_now();
        }
        a.push(&blocks[0], &mut out);
        let e = a.take_failure().map(|e| e.to_string());
        assert_eq!(e.as_deref(), Some("the sweep failed here"));
        assert!(a.take_failure().is_none());
        // held back to the end, the failure is the finish's
        let mut model = RunupModel::new(&rig).unwrap();
        let (gate, wait) = std::sync::mpsc::channel::<()>();
        model.pending = Some(std::thread::spawn(move || {
            let _ = wait.recv();
            Err(AnalysisError::Config("the sweep failed late".into()))
        }));
        let mut a = RunupAnalysis::with_model(&rig.config, model).unwrap();
        for b in &blocks {
            a.push(b, &mut out);
            assert!(a.take_failure().is_none());
        }
        drop(gate);
        let e = a.finish(&mut out).err().map(|e| e.to_string());
        assert_eq!(e.as_deref(), Some("the sweep failed late"));
    }

    #[test]
    fn predictions_made_beside_the_analysis_give_its_results_to_the_bit() {
        let (rig, blocks) = session();
        let mut a = RunupAnalysis::new(&rig).unwrap();
        let mut out = Vec::new();
        for b in &blocks {
            a.push(b, &mut out);
        }
        let inline = a.finish(&mut out).unwrap();
        let kinds: Vec<&str> = inline.alarms.iter().map(|x| x.kind).collect();
        assert!(kinds.contains(&"separation_margin"), "{kinds:?}");
        assert!(kinds.iter().any(|&k| k != "separation_margin"), "{kinds:?}");
        assert!(!inline.online_critical_speeds.is_empty());
        assert!(
            inline
                .online_critical_speeds
                .iter()
                .all(|c| c.campbell_rpm.is_some())
        );
        let inline = serde_json::to_value(&inline).unwrap();
        for release in [None, Some(blocks.len() / 3)] {
            let late = serde_json::to_value(held_back(&rig, &blocks, release)).unwrap();
            assert!(late == inline, "released at block {release:?}");
        }
    }
}
