//! The protocol table: every controller through the protocol at the table's alpha0,
//! with its envelope. Shared by `f8-protocol` and `ac-train eval`.

use std::fmt::Write;

use serde::{Deserialize, Serialize};

use crate::controller::Controller;
use crate::envelope::{envelope, Envelope, EnvelopeOptions};
use crate::protocol::{run_from_alpha, Metrics};
use crate::spec::EnvSpec;

/// The initial angles of attack of the paper's figures, deg.
pub const PAPER_ALPHA0_DEG: [f64; 5] = [25.69, 25.99, 27.0, 30.0, 35.0];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableOptions {
    pub alpha0_deg: Vec<f64>,
    pub envelope: EnvelopeOptions,
}

impl Default for TableOptions {
    fn default() -> Self {
        TableOptions {
            alpha0_deg: PAPER_ALPHA0_DEG.to_vec(),
            envelope: EnvelopeOptions::default(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub alpha0_deg: f64,
    #[serde(flatten)]
    pub metrics: Metrics,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub controller: String,
    pub cells: Vec<Cell>,
    pub envelope: Envelope,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    pub env: String,
    pub rows: Vec<Row>,
}

pub fn protocol_row(spec: &EnvSpec, controller: &dyn Controller, options: &TableOptions) -> Row {
    Row {
        controller: controller.name().to_string(),
        cells: options
            .alpha0_deg
            .iter()
            .map(|&a| Cell {
                alpha0_deg: a,
                metrics: run_from_alpha(spec, controller, a),
            })
            .collect(),
        envelope: envelope(spec, controller, &options.envelope),
    }
}

pub fn protocol_table<C: Controller>(
    spec: &EnvSpec,
    controllers: &[C],
    options: &TableOptions,
) -> Table {
    Table {
        env: spec.id.clone(),
        rows: controllers
            .iter()
            .map(|c| protocol_row(spec, c, options))
            .collect(),
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// `yes`, `no` (still flying at the end, outside the tolerance) or `diverged`.
pub fn recovered_word(m: &Metrics) -> &'static str {
    if m.recovered {
        "yes"
    } else if m.diverged {
        "diverged"
    } else {
        "no"
    }
}

const HEADERS: [&str; 7] = [
    "controller",
    "recovered",
    "J",
    "recovery [s]",
    "peak alpha [deg]",
    "altitude loss [m]",
    "peak elevator [deg]",
];

impl Table {
    /// One block per alpha0, a line per controller, then the envelopes.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "Stall-recovery protocol on {}", self.env);
        let Some(first) = self.rows.first() else {
            return s;
        };
        let name_width = self
            .rows
            .iter()
            .map(|r| r.controller.len())
            .chain([HEADERS[0].len()])
            .max()
            .unwrap_or(0);
        // J gets room for its 4 decimals under a one-letter header.
        let w: Vec<usize> = HEADERS.iter().map(|h| h.len().max(8)).collect();
        for (j, cell0) in first.cells.iter().enumerate() {
            let _ = writeln!(
                s,
                "\nalpha0 = {:.2} deg (theta0 = q0 = 0)",
                cell0.alpha0_deg
            );
            let _ = write!(s, "  {:<name_width$}", HEADERS[0]);
            for (h, w) in HEADERS.iter().zip(&w).skip(1) {
                let _ = write!(s, "  {h:>w$}");
            }
            s.push('\n');
            for row in &self.rows {
                let m = &row.cells[j].metrics;
                let _ = writeln!(
                    s,
                    "  {:<name_width$}  {:>w1$}  {:>w2$.4}  {:>w3$}  {:>w4$.2}  {:>w5$.1}  {:>w6$.2}",
                    row.controller,
                    recovered_word(m),
                    m.cost,
                    opt(m.recovery_time_s, 2),
                    m.peak_alpha_deg,
                    m.altitude_loss_m,
                    m.peak_elevator_deg,
                    w1 = w[1],
                    w2 = w[2],
                    w3 = w[3],
                    w4 = w[4],
                    w5 = w[5],
                    w6 = w[6],
                );
            }
        }
        let _ = writeln!(
            s,
            "\nrecovery envelope (largest alpha0 from which every alpha0 down to 0 recovers, \
             theta0 = q0 = 0)"
        );
        for row in &self.rows {
            let e = &row.envelope;
            let islands = if e.islands_deg.is_empty() {
                String::new()
            } else {
                format!("  (recovers again at {:?} deg)", e.islands_deg)
            };
            let _ = writeln!(
                s,
                "  {:<name_width$}  {:>6.2} deg{islands}",
                row.controller, e.alpha0_deg
            );
        }
        s
    }
}
