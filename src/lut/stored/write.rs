//! Writing a set's fields (the layout is in the parent module's doc).

use super::super::coords::SunRange;
use super::super::medium::GroupCoefficients;
use super::super::orders::{ORDER_LOOP, ORDER_LOOP_GMRES, OrderReport};
use super::super::skyview::SkyView;
use super::super::table::{Table2, Table4};
use super::super::transfer::{self, Transfer};
use super::super::{Domain, GroupLut, LutSet, Plan};
use crate::geometry::param::{Shell, SunAxis};
use glam::Vec4;

/// The writer: appends little-endian fields.
pub(super) struct Out(pub(super) Vec<u8>);

impl Out {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    pub(super) fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn usize(&mut self, v: usize) {
        self.u64(v as u64);
    }
    fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn bool(&mut self, v: bool) {
        self.u8(u8::from(v));
    }
    pub(super) fn str(&mut self, s: &str) {
        self.u32(s.len() as u32);
        self.0.extend_from_slice(s.as_bytes());
    }
    fn vec4(&mut self, v: Vec4) {
        for x in v.to_array() {
            self.f32(x);
        }
    }
    /// A count, then the texels.
    fn texels(&mut self, data: &[Vec4]) {
        self.usize(data.len());
        for v in data {
            self.vec4(*v);
        }
    }
    pub(super) fn plan(&mut self, plan: &Plan) {
        for items in [&plan.built, &plan.skipped] {
            self.u32(items.len() as u32);
            for item in items {
                self.str(&item.what);
                self.str(&item.why);
            }
        }
    }
    fn shell(&mut self, s: &Shell) {
        let (v, linear, by_depth) = s.raw();
        for x in v {
            self.f64(x);
        }
        self.opt(linear.as_ref(), |o, &(lo, hi)| {
            o.f64(lo);
            o.f64(hi);
        });
        self.opt(by_depth.as_ref(), |o, &l| o.f64(l));
    }
    fn opt<T>(&mut self, v: Option<&T>, each: impl FnOnce(&mut Out, &T)) {
        self.bool(v.is_some());
        if let Some(v) = v {
            each(self, v);
        }
    }
    fn table2(&mut self, t: &Table2) {
        self.usize(t.nx);
        self.usize(t.ny);
        self.bool(t.log);
        self.vec4(t.live);
        self.texels(&t.data);
    }
    fn table4(&mut self, t: &Table4) {
        let g = &t.grid;
        for n in [g.r, g.mu, g.mu_s, g.nu] {
            self.usize(n);
        }
        self.u8(match g.sun_axis {
            SunAxis::Twilight => 0,
            SunAxis::Even => 1,
            SunAxis::EvenWithView => 2,
        });
        self.bool(t.log);
        self.bool(t.geometric_mu_s);
        self.vec4(t.live);
        self.texels(&t.data);
    }
    fn opt_table4(&mut self, t: Option<&Table4>) {
        self.opt(t, |o, t| o.table4(t));
    }
    fn coefficients(&mut self, c: &GroupCoefficients) {
        self.usize(c.first_channel);
        self.usize(c.lanes);
        for v in [
            c.rayleigh_scattering,
            c.mie_scattering,
            c.mie_extinction,
            c.ozone_absorption,
            c.solar_irradiance,
            c.ground_albedo,
        ] {
            self.vec4(v);
        }
    }
    fn sun_axis(&mut self, a: &SunRange) {
        let (lo, hi) = a.range();
        self.f64(lo);
        self.f64(hi);
        self.f64(a.crowd());
        self.f64(a.centre());
    }
    fn transfer(&mut self, t: &Transfer) {
        self.shell(&t.shell);
        self.usize(t.n_r);
        self.usize(t.n_mu_s);
        self.sun_axis(&t.sun_axis);
        self.f64(t.altitude_slope);
        self.usize(t.texels.len());
        for texel in &t.texels {
            for v in texel {
                self.vec4(*v);
            }
        }
        self.f32(t.mie_k.0);
        self.f32(t.mie_k.1);
        self.f32(t.f_max);
    }
    fn group(&mut self, g: &GroupLut) {
        self.coefficients(&g.coefficients);
        self.shell(&g.sun.shell);
        self.table2(&g.sun.table);
        self.f64(g.sun.sun_angular_radius);
        self.opt_table4(g.single.rayleigh.as_ref());
        self.opt_table4(g.single.mie.as_ref());
        self.opt_table4(g.multiple.as_ref());
        self.shell(&g.irradiance.shell);
        self.table2(&g.irradiance.table);
        self.sun_axis(&g.irradiance.sun_axis);
        self.opt_table4(g.lobe_density.as_ref());
        self.opt(g.transfer.as_ref(), |o, t| o.transfer(t));
    }
    fn skyview(&mut self, s: &SkyView) {
        self.usize(s.half);
        self.usize(s.azimuth);
        self.f64(s.horizon_zenith);
        self.usize(s.groups);
        self.usize(s.cells.len());
        for c in &s.cells {
            self.vec4(c.rayleigh);
            self.vec4(c.mie);
            self.vec4(c.rest);
        }
    }
    fn domain(&mut self, d: &Domain) {
        match *d {
            Domain::Full => self.u8(0),
            Domain::Scene {
                observer_radius,
                mu_s,
                ground_views,
            } => {
                self.u8(1);
                self.f64(observer_radius);
                self.f64(mu_s);
                self.bool(ground_views);
            }
            Domain::Transmittance => self.u8(2),
            Domain::Altitude { observer_radius } => {
                self.u8(3);
                self.f64(observer_radius);
            }
        }
    }
    fn orders(&mut self, r: &OrderReport) {
        self.u32(r.orders_computed);
        self.u8(match r.method {
            ORDER_LOOP => 0,
            transfer::METHOD => 1,
            // A transmittance-only set runs no orders and names no method.
            "" => 2,
            ORDER_LOOP_GMRES => 3,
            _ => 255,
        });
        self.bool(r.converged);
        for x in [
            r.last_order_rel,
            r.ratio,
            r.tail_rel,
            r.estimated_remaining_rel,
        ] {
            self.f64(x);
        }
        self.usize(r.order_norms.len());
        for x in &r.order_norms {
            self.f64(*x);
        }
        self.opt(r.light_orders.as_ref(), |o, l| {
            o.u32(l.from);
            o.usize(l.steps);
            o.usize(l.density_view_texels);
        });
    }
    pub(super) fn payload(&mut self, set: &LutSet) {
        self.domain(&set.domain);
        self.shell(&set.shell);
        self.shell(&set.columns.shell);
        self.table2(&set.columns.table);
        self.usize(set.groups.len());
        for g in &set.groups {
            self.group(g);
        }
        self.opt(set.skyview.as_ref(), |o, s| o.skyview(s));
        self.orders(&set.orders);
        let t = &set.timing_ms;
        for x in [t.transmittance, t.orders, t.single, t.total] {
            self.f64(x);
        }
        self.bool(set.direct_sun);
        self.usize(set.lobe_steps);
    }
}
