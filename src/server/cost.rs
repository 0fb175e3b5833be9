//! What a request may cost, decided before any work starts: a build's cost grows with the
//! number of scattering orders, the tolerance (which sets how many orders converge), and the
//! channel groups times the quality's table sizes. The core accepts what is physically
//! meaningful (up to 256 orders, any tolerance in (0, 1), 64 wavelengths); the service
//! refuses what would hold a worker for minutes (docs/reliability.md §4).

use super::error::ApiError;
use crate::atmosphere::Atmosphere;
use crate::lut::{DEFAULT_MAX_ORDERS, LutOptions, Quality};

/// Most orders a request may ask for: the cap the converging loop uses itself.
pub const MAX_ORDERS: u32 = DEFAULT_MAX_ORDERS;
/// Smallest tolerance a request may ask for (below it, the loop runs to the order cap).
pub const MIN_TOLERANCE: f64 = 1e-6;
/// Largest build cost, in channel groups (four wavelengths each) × the quality's weight:
/// `earth-spectral` (16 wavelengths) at `high` is the most a build may cost.
pub const MAX_COST: usize = 24;

/// Relative cost of a channel group's tables at each quality.
fn weight(q: Quality) -> usize {
    match q {
        Quality::Draft => 1,
        Quality::Balanced => 2,
        Quality::High => 6,
    }
}

/// Refuses a request whose build would cost more than the service allows: 422 for an option
/// over its limit (naming it), 413 for channels × quality over the budget.
pub fn check(atmosphere: &Atmosphere, options: &LutOptions) -> Result<(), ApiError> {
    if let Some(n) = options.max_orders
        && n > MAX_ORDERS
    {
        return Err(ApiError::invalid(
            "max_orders",
            format!("must be at most {MAX_ORDERS} on this service (the cost limit), is {n}"),
        ));
    }
    if options.tolerance < MIN_TOLERANCE {
        return Err(ApiError::invalid(
            "tolerance",
            format!(
                "must be at least {MIN_TOLERANCE:e} on this service (the cost limit), is {:e}",
                options.tolerance
            ),
        ));
    }
    let groups = atmosphere.channels().div_ceil(4);
    let cost = groups * weight(options.quality);
    if cost > MAX_COST {
        return Err(ApiError::TooLarge {
            field: Some("atmosphere.wavelengths_nm".into()),
            detail: format!(
                "atmosphere.wavelengths_nm: {} wavelengths at quality {} cost {cost} units, over the limit of {MAX_COST} \
                 (a unit is four wavelengths at draft; balanced costs 2, high 6): use fewer wavelengths or a lower quality",
                atmosphere.channels(),
                options.quality.name()
            ),
        });
    }
    Ok(())
}
