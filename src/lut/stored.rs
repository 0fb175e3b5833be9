//! The stored form of a LUT set: a versioned, checksummed blob that another process (a replica
//! behind the same load balancer, through the server's store) can read back instead of
//! building the set again. Pure computation: bytes in, bytes out; no I/O, no async.
//!
//! Layout, every integer and float little-endian:
//!
//! ```text
//! 0   magic          8 bytes  "SKYLUT\r\n"
//! 8   format         u32      FORMAT_VERSION (this layout)
//! 12  header bytes   u32      length of the header section
//! 16  payload bytes  u64      length of the payload
//! 24  checksum       u32      CRC-32 (IEEE) of header section and payload
//! 28  reserved       u32      0
//! 32  header         crate version, the canonical key the set answers (`LutKey::canonical`),
//!                    the plan (what was built and skipped, and why)
//!     payload        domain, shell, column table, channel groups (each table's shape, then
//!                    its texels as f32), sky-view table, order report, timings
//! ```
//!
//! Texels are written straight from the tables into the blob and read straight from the blob
//! into the new tables: one copy each way. A blob that fails any check — magic, format, crate
//! version, lengths, checksum, key, or a malformed field — is refused with a [`StoredError`];
//! nothing of it is used. The media are not stored: they are a function of the atmosphere,
//! whose canonical key the header holds.

use super::medium::{GroupCoefficients, Media};
use super::multiple::IrradianceTable;
use super::orders::{ORDER_LOOP, OrderReport};
use super::single::SingleScattering;
use super::skyview::{Components, SkyView};
use super::table::{Grid4, Table2, Table4};
use super::transfer::{self, Texel, Transfer};
use super::transmittance::{ColumnTable, SunTransmittance};
use super::{Domain, GroupLut, LutKey, LutOptions, LutSet, Plan, PlanItem, StageTimings};
use crate::atmosphere::Atmosphere;
use crate::geometry::param::{Shell, SunAxis};
use glam::Vec4;
use std::fmt;
use std::sync::Arc;

/// The first eight bytes of every stored set.
pub const MAGIC: [u8; 8] = *b"SKYLUT\r\n";
/// The version of this layout; raised whenever it changes.
pub const FORMAT_VERSION: u32 = 1;
/// The crate that wrote a set must be the one reading it: tables may change between versions.
const CRATE_VERSION: &str = env!("CARGO_PKG_VERSION");
const FIXED: usize = 32;

/// Why a blob was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StoredError {
    /// Shorter than its fixed header, or than the lengths the header gives.
    Truncated,
    BadMagic,
    /// Written in another layout.
    Format(u32),
    /// Written by another version of the crate.
    CrateVersion(String),
    /// Longer than the lengths the header gives.
    TrailingBytes,
    Checksum {
        stored: u32,
        computed: u32,
    },
    /// The set of another key (a hash collision or a misplaced value).
    WrongKey,
    /// A field out of its range (an unknown tag, a size that does not add up).
    Malformed(&'static str),
}

impl fmt::Display for StoredError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StoredError::Truncated => f.write_str("truncated"),
            StoredError::BadMagic => f.write_str("not a stored LUT set (bad magic)"),
            StoredError::Format(v) => write!(f, "format {v}, this build reads {FORMAT_VERSION}"),
            StoredError::CrateVersion(v) => {
                write!(f, "written by skyserve {v}, this is {CRATE_VERSION}")
            }
            StoredError::TrailingBytes => f.write_str("bytes after the payload"),
            StoredError::Checksum { stored, computed } => {
                write!(f, "checksum {computed:08x}, header says {stored:08x}")
            }
            StoredError::WrongKey => f.write_str("the set of another key"),
            StoredError::Malformed(what) => write!(f, "malformed: {what}"),
        }
    }
}

impl std::error::Error for StoredError {}

type Result<T> = std::result::Result<T, StoredError>;

/// The stored form of `set`, which answers requests for `key` (the key it was built for,
/// which may name a smaller domain than the set's own: a scene seen from space gets the full
/// set).
pub fn write(set: &LutSet, key: &LutKey) -> Vec<u8> {
    let mut header = Out(Vec::with_capacity(4096));
    header.str(CRATE_VERSION);
    header.str(&key.canonical());
    header.plan(&set.plan);
    let mut out = Out(Vec::with_capacity(
        FIXED + header.0.len() + set.bytes() + 4096,
    ));
    out.0.extend_from_slice(&MAGIC);
    out.u32(FORMAT_VERSION);
    out.u32(header.0.len() as u32);
    out.u64(0); // payload length, patched below
    out.u32(0); // checksum, patched below
    out.u32(0);
    out.0.extend_from_slice(&header.0);
    let payload_at = out.0.len();
    out.payload(set);
    let payload_len = (out.0.len() - payload_at) as u64;
    out.0[16..24].copy_from_slice(&payload_len.to_le_bytes());
    let crc = crc32fast::hash(&out.0[FIXED..]);
    out.0[24..28].copy_from_slice(&crc.to_le_bytes());
    out.0
}

/// The set `blob` holds, if it is whole, of this layout and crate version, and the set of
/// `key`; `atmosphere` and `options` are those `key` was made from.
pub fn read(
    blob: &[u8],
    atmosphere: Arc<Atmosphere>,
    options: LutOptions,
    key: &LutKey,
) -> Result<LutSet> {
    let fixed = blob.get(..FIXED).ok_or(StoredError::Truncated)?;
    if fixed[..8] != MAGIC {
        return Err(StoredError::BadMagic);
    }
    let mut f = In(&fixed[8..]);
    let format = f.u32()?;
    if format != FORMAT_VERSION {
        return Err(StoredError::Format(format));
    }
    let header_len = f.u32()? as usize;
    let payload_len = usize::try_from(f.u64()?).map_err(|_| StoredError::Truncated)?;
    let stored = f.u32()?;
    let total = header_len
        .checked_add(payload_len)
        .and_then(|n| n.checked_add(FIXED))
        .ok_or(StoredError::Truncated)?;
    if blob.len() < total {
        return Err(StoredError::Truncated);
    }
    if blob.len() > total {
        return Err(StoredError::TrailingBytes);
    }
    let computed = crc32fast::hash(&blob[FIXED..]);
    if computed != stored {
        return Err(StoredError::Checksum { stored, computed });
    }
    let mut h = In(&blob[FIXED..FIXED + header_len]);
    let version = h.str()?;
    if version != CRATE_VERSION {
        return Err(StoredError::CrateVersion(version.to_string()));
    }
    if h.str()? != key.canonical() {
        return Err(StoredError::WrongKey);
    }
    let plan = h.plan()?;
    let mut p = In(&blob[FIXED + header_len..]);
    let set = p.payload(atmosphere, options, plan)?;
    if !p.0.is_empty() {
        return Err(StoredError::Malformed("payload longer than its fields"));
    }
    Ok(set)
}

/// The writer: appends little-endian fields.
struct Out(Vec<u8>);

impl Out {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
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
    fn str(&mut self, s: &str) {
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
    fn plan(&mut self, plan: &Plan) {
        for items in [&plan.built, &plan.skipped] {
            self.u32(items.len() as u32);
            for item in items {
                self.str(&item.what);
                self.str(&item.why);
            }
        }
    }
    fn shell(&mut self, s: &Shell) {
        let (v, linear) = s.raw();
        for x in v {
            self.f64(x);
        }
        self.opt(linear.as_ref(), |o, &(lo, hi)| {
            o.f64(lo);
            o.f64(hi);
        });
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
    fn transfer(&mut self, t: &Transfer) {
        self.shell(&t.shell);
        self.usize(t.n_r);
        self.usize(t.n_mu_s);
        self.f64(t.mu_s_range.0);
        self.f64(t.mu_s_range.1);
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
        self.f64(g.irradiance.mu_s_range.0);
        self.f64(g.irradiance.mu_s_range.1);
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
    }
    fn payload(&mut self, set: &LutSet) {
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

/// The reader: takes little-endian fields off the front of a slice, refusing to read past
/// its end (so a corrupt count can never make it allocate more than the blob holds).
struct In<'a>(&'a [u8]);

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
    fn u32(&mut self) -> Result<u32> {
        self.array().map(u32::from_le_bytes)
    }
    fn u64(&mut self) -> Result<u64> {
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
    fn bool(&mut self) -> Result<bool> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(StoredError::Malformed("flag")),
        }
    }
    fn str(&mut self) -> Result<&'a str> {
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
    fn plan(&mut self) -> Result<Plan> {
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
        Ok(Shell::from_raw(v, linear))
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
        let live = self.vec4()?;
        let data = self.texels(cells)?;
        Ok(Table4 {
            grid,
            data,
            log,
            live,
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
        let mu_s_range = (self.f64()?, self.f64()?);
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
            mu_s_range,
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
            mu_s_range: (self.f64()?, self.f64()?),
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
            _ => return Err(StoredError::Malformed("order method")),
        };
        let converged = self.bool()?;
        let [last_order_rel, ratio, tail_rel, estimated_remaining_rel] =
            [self.f64()?, self.f64()?, self.f64()?, self.f64()?];
        let (n, bytes) = self.items(8)?;
        let mut sub = In(bytes);
        let order_norms = (0..n).map(|_| sub.f64()).collect::<Result<Vec<_>>>()?;
        Ok(OrderReport {
            orders_computed,
            method,
            converged,
            last_order_rel,
            ratio,
            tail_rel,
            estimated_remaining_rel,
            order_norms,
        })
    }
    fn payload(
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
