"""skyserve's own check for schemathesis: schema-valid data is accepted, except where a rule
joins fields in a way JSON Schema cannot state.

schemathesis's built-in `positive_data_acceptance` expects every schema-valid request to be
answered 2xx. A few of skyserve's rules relate one field to another (every per-wavelength array
holds one value per wavelength; the top of the atmosphere lies above the ground; `mips` is at
most log2(face_size) + 1; a sun is given by angles *or* by a place and time, never both, which
query parameters cannot express), so a generator that reads only the schema sends requests that
break them. This check replaces the built-in one (the script excludes it): a schema-valid request
may be refused only with a 422 problem whose `field` is one of the cross-field rules below, or
with a 413 naming the cost limit, or a 503 (busy). Any other refusal of schema-valid data, or a
422 naming another field, fails the run: the schema then says less than the server enforces.
"""

import json
import re

import schemathesis

# Fields whose rules join another field; each line names the rule.
CROSS_FIELD = [
    # one value per entry of wavelengths_nm
    r"atmosphere\.(solar_irradiance|ground_albedo)(\[\d+\])?",
    r"atmosphere\.(rayleigh|mie|ozone)\.\w+_per_m(\[\d+\])?",
    # mie scattering ≤ mie extinction, per wavelength
    r"atmosphere\.mie\.scattering_per_m(\[\d+\])?",
    # top_radius_m > bottom_radius_m; the shell no thicker than the planet allows
    r"atmosphere\.(top_radius_m|bottom_radius_m)",
    # scale heights and the ozone layer must fit in the shell
    r"atmosphere\.(rayleigh|mie)\.scale_height_m",
    r"atmosphere\.ozone\.(peak_altitude_m|half_width_m)",
    # the observer within 100 top radii of the planet's centre
    r"observer\.altitude_m|altitude_m",
    # the sun by angles or by place and time, not both; a place needs latitude, longitude, time
    r"sun(\.\w+)?|sun_zenith_deg|sun_azimuth_deg|latitude_deg|longitude_deg|time|elevation_m",
    # mips ≤ log2(face_size) + 1; prefilter implies a cube map in EXR
    # face_size only with a cube layout
    # compression and half only with format exr; half not with the sun disc
    r"mips|prefilter|layout|format|face_size|compression|half",
    # far_m > near_m; W·H·D ≤ 2²¹
    r"far_m|near_m|size",
    # domain full takes no observer or sun; scene needs a sun
    r"domain|observer",
    # radiance images need three wavelengths, or channels at 680, 550 and 440 nm
    r"units",
]
CROSS = re.compile("^(" + "|".join(CROSS_FIELD) + ")$")


def _problem(response):
    try:
        return json.loads(response.content or b"{}")
    except ValueError:
        return {}


@schemathesis.check
def positive_data_acceptance_beyond_schema(ctx, response, case):
    meta = case.meta
    if meta is None or not meta.generation.mode.is_positive:
        return None
    status = response.status_code
    if 200 <= status < 400 or status == 503:
        return None
    body = _problem(response)
    field = body.get("field") or ""
    if status == 422 and CROSS.match(field):
        return None
    if status == 413 and body.get("type") == "urn:skyserve:problem:too-large":
        return None
    raise AssertionError(
        f"Schema-valid data refused with {status} naming `{field}` "
        f"(not a cross-field rule): {body.get('detail', '')}"
    )
