//! The build plan: what was computed, what was left out, and why. Returned with every answer.

use super::options::LutOptions;
use super::orders::OrderReport;
use super::quality::QualitySpec;
use super::table::Grid4;
use crate::atmosphere::Atmosphere;
use crate::atmosphere::spectrum::SpectralRule;
use serde::Serialize;

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PlanItem {
    pub what: String,
    pub why: String,
}

#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct Plan {
    pub built: Vec<PlanItem>,
    pub skipped: Vec<PlanItem>,
}

impl Plan {
    /// The leave-out rules that follow from the atmosphere and options alone.
    pub fn for_media(a: &Atmosphere, options: &LutOptions) -> Plan {
        let mut p = Plan::default();
        let nm: Vec<String> = a.wavelengths_nm.iter().map(|l| format!("{l}")).collect();
        p.built(
            "spectral sampling",
            format!(
                "{} nm; {}",
                nm.join(", "),
                SpectralRule::of(&a.wavelengths_nm).describe(a.channels())
            ),
        );
        if a.rayleigh.is_none() {
            p.skip(
                "rayleigh",
                "no Rayleigh medium (absent or all coefficients zero)",
            );
        }
        if a.mie.is_none() {
            p.skip(
                "mie",
                "no Mie medium: no Mie table, no Mie phase, no Mie extinction",
            );
        }
        if a.ozone.is_none() {
            p.skip("ozone", "no ozone: no absorption term");
        }
        if options.max_orders == Some(1) {
            p.skip(
                "multiple scattering",
                "max_orders = 1 asks for single scattering",
            );
        }
        p
    }

    pub fn built(&mut self, what: impl Into<String>, why: impl Into<String>) {
        self.built.push(PlanItem {
            what: what.into(),
            why: why.into(),
        });
    }

    /// Whether the plan built `what` (a [`PlanItem::what`]).
    pub fn has_built(&self, what: &str) -> bool {
        self.built.iter().any(|i| i.what == what)
    }

    pub fn skip(&mut self, what: impl Into<String>, why: impl Into<String>) {
        self.skipped.push(PlanItem {
            what: what.into(),
            why: why.into(),
        });
    }

    /// `grid`: the multiple-scattering grid the orders ran on.
    pub fn record_orders(&mut self, o: &OrderReport, spec: &QualitySpec, grid: Grid4) {
        if o.orders_computed >= 2 {
            let g = grid;
            self.built(
                "multiple scattering",
                format!(
                    "orders 2–{} on {}×{}×{}×{}, {} directions{}; {}",
                    o.orders_computed,
                    g.r,
                    g.mu,
                    g.mu_s,
                    g.nu,
                    spec.directions.0 * spec.directions.1,
                    o.light_orders.map_or(String::new(), |l| format!(
                        " (orders {} and up: {} segments per ray, the density on {} view \
                         texels)",
                        l.from, l.steps, l.density_view_texels
                    )),
                    if o.converged {
                        format!("converged (last order {:.2e} relative)", o.last_order_rel)
                    } else {
                        format!(
                            "cap reached, estimated remaining error {:.2e}",
                            o.estimated_remaining_rel
                        )
                    }
                ),
            );
            self.built(
                "ground irradiance",
                "orders 1 and up, for the ground bounce",
            );
        }
    }

    /// One line for logs and the `X-Sky-Plan` header.
    pub fn summary(&self) -> String {
        let b: Vec<&str> = self.built.iter().map(|i| i.what.as_str()).collect();
        let s: Vec<&str> = self.skipped.iter().map(|i| i.what.as_str()).collect();
        format!("built={}; skipped={}", b.join(","), s.join(","))
    }
}
