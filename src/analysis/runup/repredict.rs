//! A measured run-up held against another model (the diagnosis' candidates): the balance
//! refitted and the predictions recomputed from the measured 1X cut by the pure
//! `RunupModel::held`, everything measured kept; no streaming analysis.

use super::*;

impl RunupAnalysis {
    /// `measured` held against the unbalance response of the rig `config` describes (the
    /// diagnosis asks it of models with a candidate effect added): the balance refitted, the
    /// critical speeds and the predicted 1X recomputed from the measured 1X cut, everything
    /// measured kept. No Campbell or burst prediction (`RunupModel::for_response`), and no
    /// streaming analysis: `RunupModel::held`, the function the live results use too.
    pub fn repredicted(
        rig: &RigModel,
        measured: &RunupResults,
    ) -> Result<RunupResults, AnalysisError> {
        Self::repredicted_with(rig, measured, true)
    }

    /// `repredicted` without the waterfall's branches (no whirl modes solved at their speeds):
    /// the 1X response and its critical speeds only, what the diagnosis' fit evaluates.
    pub fn repredicted_response(
        rig: &RigModel,
        measured: &RunupResults,
    ) -> Result<RunupResults, AnalysisError> {
        Self::repredicted_with(rig, measured, false)
    }

    pub(super) fn repredicted_with(
        rig: &RigModel,
        measured: &RunupResults,
        with_branches: bool,
    ) -> Result<RunupResults, AnalysisError> {
        let config = &rig.config;
        let top = measured
            .order_1x
            .iter()
            .map(|p| p.speed_rpm)
            .fold(0.0, f64::max);
        let branches = match with_branches {
            true => crate::dsp::waterfall::branches(
                &measured.waterfall_peaks,
                branch_min_points(measured),
            ),
            false => Vec::new(),
        };
        let branch_rpm: Vec<f64> = branches.iter().map(|b| b.speed_rpm).collect();
        let mut model = RunupModel::for_response_and_branches(
            rig,
            1.15 * top + 2.0 * GRID_STEP_RPM,
            &branch_rpm,
        )?;
        let natural = std::mem::take(&mut model.natural_hz);
        let units: Vec<(Vec<C64>, C64)> = measured
            .order_1x
            .iter()
            .map(|p| (model.unit_at(p.speed_rpm), p.complex()))
            .collect();
        let cut = Cut {
            one_x: &measured.order_1x,
            units: &units,
            vibration: measured.one_x_source == "vibration",
            max_point: measured
                .order_1x
                .iter()
                .max_by(|x, y| x.speed_rpm.total_cmp(&y.speed_rpm))
                .map(|p| (p.time_s, p.speed_rpm)),
        };
        let critical = critical_settings(&config.processing.runup);
        let limits = Limits {
            critical: &critical,
            acceptance: &config.acceptance,
        };
        let mut r = model.held(&limits, &cut, measured.clone());
        r.waterfall_branches = branches
            .into_iter()
            .zip(natural.into_iter().map(|(_, hz)| hz))
            .collect();
        Ok(r)
    }
}
