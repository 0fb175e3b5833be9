//! Reading a set's fields back, refusing anything out of range (the layout is in the
//! parent module's doc).

use super::super::coords::SunRange;
use super::super::medium::{GroupCoefficients, Media};
use super::super::multiple::IrradianceTable;
use super::super::orders::{LightOrders, ORDER_LOOP, ORDER_LOOP_GMRES, OrderReport};
use super::super::single::SingleScattering;
use super::super::skyview::{Components, SkyView};
use super::super::table::{Grid4, Table2, Table4};
use super::super::transfer::{self, Texel, Transfer};
use super::super::transmittance::{ColumnTable, SunTransmittance};
use super::super::{Domain, GroupLut, LutOptions, LutSet, Plan, PlanItem, StageTimings};
use super::{Result, StoredError};
use crate::atmosphere::Atmosphere;
use crate::geometry::param::{Shell, SunAxis};
use glam::Vec4;
use std::sync::Arc;

/// The reader: takes little-endian fields off the front of a slice, refusing to read past
/// its end (so a corrupt count can never make it allocate more than the blob holds).
pub(super) struct In<'a>(pub(super) &'a [u8]);

impl<'a> In<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if self.0.len() < n {
            return Err(StoredError::Truncated);
        }
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        Ok(head)
    }
    fn array<const N: usize>(&mut self) -> Result<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }
    fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }
    pub(super) fn u32(&mut self) -> Result<u32> {
        self.array().map(u32::from_le_bytes)
    }
    pub(super) fn u64(&mut self) -> Result<u64> {
        self.array().map(u64::from_le_bytes)
    }
    fn usize(&mut self) -> Result<usize> {
        usize::try_from(self.u64()?).map_err(|_| StoredError::Malformed("size"))
    }
    fn f32(&mut self) -> Result<f32> {
        self.array().map(f32::from_le_bytes)
    }
    fn f64(&mut self) -> Result<f64> {
        self.array().map(f64::from_le_bytes)
    }
    /// A 1-D sun axis ([`SunRange`]): its ends, its crowding (finite and not negative, or the
    /// axis would not be monotone) and its finite centre.
    fn sun_axis(&mut self) -> Result<SunRange> {
        let range = (self.f64()?, self.f64()?);
        let c = self.f64()?;
        let centre = self.f64()?;
        if c.is_finite() && c >= 0.0 && centre.is_finite() {
            Ok(SunRange::new(range, c).centred(centre))
        } else {
            Err(StoredError::Malformed("sun axis"))
        }
    }
    fn bool(&mut self) -> Result<bool> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(StoredError::Malformed("flag")),
        }
    }
    pub(super) fn str(&mut self) -> Result<&'a str> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.take(n)?).map_err(|_| StoredError::Malformed("text"))
    }
    fn vec4(&mut self) -> Result<Vec4> {
        let b: [u8; 16] = self.array()?;
        let lane = |i: usize| f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        Ok(Vec4::new(lane(0), lane(4), lane(8), lane(12)))
    }
    /// `n` items of `size` bytes each, checked against what is left before anything is
    /// allocated.
    fn items(&mut self, size: usize) -> Result<(usize, &'a [u8])> {
        let n = self.usize()?;
        let bytes = n.checked_mul(size).ok_or(StoredError::Malformed("count"))?;
        Ok((n, self.take(bytes)?))
    }
    fn texels(&mut self, expected: usize) -> Result<Vec<Vec4>> {
        let (n, bytes) = self.items(16)?;
        if n != expected {
            return Err(StoredError::Malformed("texel count"));
        }
        let mut sub = In(bytes);
        (0..n).map(|_| sub.vec4()).collect()
    }
    pub(super) fn plan(&mut self) -> Result<Plan> {
        let mut lists = [Vec::new(), Vec::new()];
        for list in &mut lists {
            let n = self.u32()?;
            for _ in 0..n {
                let what = self.str()?.to_string();
                let why = self.str()?.to_string();
                list.push(PlanItem { what, why });
            }
        }
        let [built, skipped] = lists;
        Ok(Plan { built, skipped })
    }
    fn shell(&mut self) -> Result<Shell> {
        let mut v = [0.0; 5];
        for x in &mut v {
            *x = self.f64()?;
        }
        let linear = self.opt(|i| Ok((i.f64()?, i.f64()?)))?;
        let by_depth = self.opt(|i| i.f64())?;
        if by_depth.is_some_and(|l| !(l.is_finite() && l > 0.0)) {
            return Err(StoredError::Malformed("shell: depth scale of the rows"));
        }
        Ok(Shell::from_raw(v, linear, by_depth))
    }
    fn opt<T>(&mut self, each: impl FnOnce(&mut Self) -> Result<T>) -> Result<Option<T>> {
        if self.bool()? {
            each(self).map(Some)
        } else {
            Ok(None)
        }
    }
    fn table2(&mut self) -> Result<Table2> {
        let nx = self.usize()?;
        let ny = self.usize()?;
        let log = self.bool()?;
        let live = self.vec4()?;
        let cells = nx.checked_mul(ny).ok_or(StoredError::Malformed("size"))?;
        let data = self.texels(cells)?;
        Ok(Table2 {
            nx,
            ny,
            data,
            log,
            live,
        })
    }
    fn table4(&mut self) -> Result<Table4> {
        let [r, mu, mu_s, nu] = [self.usize()?, self.usize()?, self.usize()?, self.usize()?];
        let sun_axis = match self.u8()? {
            0 => SunAxis::Twilight,
            1 => SunAxis::Even,
            2 => SunAxis::EvenWithView,
            _ => return Err(StoredError::Malformed("sun axis")),
        };
        let grid = Grid4 {
            r,
            mu,
            mu_s,
            nu,
            sun_axis,
        };
        let cells = [r, mu, mu_s, nu]
            .into_iter()
            .try_fold(1usize, usize::checked_mul)
            .ok_or(StoredError::Malformed("size"))?;
        let log = self.bool()?;
        let geometric_mu_s = self.bool()?;
        let live = self.vec4()?;
        let data = self.texels(cells)?;
        Ok(Table4 {
            grid,
            data,
            log,
            live,
            geometric_mu_s,
        })
    }
    fn opt_table4(&mut self) -> Result<Option<Table4>> {
        self.opt(Self::table4)
    }
    fn coefficients(&mut self) -> Result<GroupCoefficients> {
        let first_channel = self.usize()?;
        let lanes = self.usize()?;
        let mut v = [Vec4::ZERO; 6];
        for x in &mut v {
            *x = self.vec4()?;
        }
        let [r, ms, me, oz, sun, albedo] = v;
        Ok(GroupCoefficients {
            first_channel,
            lanes,
            rayleigh_scattering: r,
            mie_scattering: ms,
            mie_extinction: me,
            ozone_absorption: oz,
            solar_irradiance: sun,
            ground_albedo: albedo,
        })
    }
    fn transfer(&mut self) -> Result<Transfer> {
        let shell = self.shell()?;
        let n_r = self.usize()?;
        let n_mu_s = self.usize()?;
        let sun_axis = self.sun_axis()?;
        let altitude_slope = self.f64()?;
        if !(0.0..=1.0).contains(&altitude_slope) {
            return Err(StoredError::Malformed("transfer altitude slope"));
        }
        let (n, bytes) = self.items(std::mem::size_of::<Texel>())?;
        if Some(n) != n_r.checked_mul(n_mu_s) {
            return Err(StoredError::Malformed("transfer texel count"));
        }
        let mut sub = In(bytes);
        let mut texels = Vec::with_capacity(n);
        for _ in 0..n {
            let mut t: Texel = [Vec4::ZERO; 8];
            for v in &mut t {
                *v = sub.vec4()?;
            }
            texels.push(t);
        }
        let mie_k = (self.f32()?, self.f32()?);
        let f_max = self.f32()?;
        Ok(Transfer {
            shell,
            n_r,
            n_mu_s,
            sun_axis,
            altitude_slope,
            texels,
            mie_k,
            f_max,
        })
    }
    fn group(&mut self) -> Result<GroupLut> {
        let coefficients = self.coefficients()?;
        let sun = SunTransmittance {
            shell: self.shell()?,
            table: self.table2()?,
            sun_angular_radius: self.f64()?,
        };
        let single = SingleScattering {
            rayleigh: self.opt_table4()?,
            mie: self.opt_table4()?,
        };
        let multiple = self.opt_table4()?;
        let irradiance = IrradianceTable {
            shell: self.shell()?,
            table: self.table2()?,
            sun_axis: self.sun_axis()?,
        };
        let lobe_density = self.opt_table4()?;
        let transfer = self.opt(Self::transfer)?;
        Ok(GroupLut {
            coefficients,
            sun,
            single,
            multiple,
            irradiance,
            lobe_density,
            transfer,
        })
    }
    fn skyview(&mut self) -> Result<SkyView> {
        let half = self.usize()?;
        let azimuth = self.usize()?;
        let horizon_zenith = self.f64()?;
        let groups = self.usize()?;
        let (n, bytes) = self.items(48)?;
        let expected = [2, half, azimuth, groups]
            .into_iter()
            .try_fold(1usize, usize::checked_mul);
        if Some(n) != expected {
            return Err(StoredError::Malformed("sky-view cell count"));
        }
        let mut sub = In(bytes);
        let cells = (0..n)
            .map(|_| {
                Ok(Components {
                    rayleigh: sub.vec4()?,
                    mie: sub.vec4()?,
                    rest: sub.vec4()?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(SkyView {
            half,
            azimuth,
            horizon_zenith,
            groups,
            cells,
        })
    }
    fn domain(&mut self) -> Result<Domain> {
        Ok(match self.u8()? {
            0 => Domain::Full,
            1 => Domain::Scene {
                observer_radius: self.f64()?,
                mu_s: self.f64()?,
                ground_views: self.bool()?,
            },
            2 => Domain::Transmittance,
            3 => Domain::Altitude {
                observer_radius: self.f64()?,
            },
            _ => return Err(StoredError::Malformed("domain")),
        })
    }
    fn orders(&mut self) -> Result<OrderReport> {
        let orders_computed = self.u32()?;
        let method = match self.u8()? {
            0 => ORDER_LOOP,
            1 => transfer::METHOD,
            2 => "",
            3 => ORDER_LOOP_GMRES,
            _ => return Err(StoredError::Malformed("order method")),
        };
        let converged = self.bool()?;
        let [last_order_rel, ratio, tail_rel, estimated_remaining_rel] =
            [self.f64()?, self.f64()?, self.f64()?, self.f64()?];
        let (n, bytes) = self.items(8)?;
        let mut sub = In(bytes);
        let order_norms = (0..n).map(|_| sub.f64()).collect::<Result<Vec<_>>>()?;
        let light_orders = self.opt(|i| {
            Ok(LightOrders {
                from: i.u32()?,
                steps: i.usize()?,
                density_view_texels: i.usize()?,
            })
        })?;
        Ok(OrderReport {
            orders_computed,
            method,
            converged,
            last_order_rel,
            ratio,
            tail_rel,
            estimated_remaining_rel,
            order_norms,
            light_orders,
        })
    }
    pub(super) fn payload(
        &mut self,
        atmosphere: Arc<Atmosphere>,
        options: LutOptions,
        plan: Plan,
    ) -> Result<LutSet> {
        let domain = self.domain()?;
        let shell = self.shell()?;
        let columns = ColumnTable {
            shell: self.shell()?,
            table: self.table2()?,
        };
        let n = self.usize()?;
        if n > atmosphere.channels().div_ceil(4) {
            return Err(StoredError::Malformed("channel groups"));
        }
        let groups = (0..n).map(|_| self.group()).collect::<Result<Vec<_>>>()?;
        let skyview = self.opt(Self::skyview)?;
        let orders = self.orders()?;
        let [transmittance, orders_ms, single, total] =
            [self.f64()?, self.f64()?, self.f64()?, self.f64()?];
        let direct_sun = self.bool()?;
        let lobe_steps = self.usize()?;
        Ok(LutSet {
            media: Media::new(&atmosphere),
            atmosphere,
            options,
            shell,
            columns,
            groups,
            domain,
            skyview,
            orders,
            plan,
            timing_ms: StageTimings {
                transmittance,
                orders: orders_ms,
                single,
                total,
            },
            direct_sun,
            lobe_steps,
        })
    }
}
