openapi: 3.1.0
info:
  title: skyserve
  version: 0.1.0
  summary: Physically based sky radiance and HDR environment maps over HTTP.
  description: |
    Multi-order atmospheric scattering (Rayleigh, Mie, ozone) precomputed into look-up tables
    (LUTs), cached by the canonical atmosphere, and answered as radiance values or baked
    equirectangular environment maps (OpenEXR, Radiance .hdr, PNG preview).

    Conventions: SI units at the boundary (metres, m⁻¹, W·m⁻²·sr⁻¹·nm⁻¹, cd/m²); observer
    frame +Y up (zenith), −Z north, +X east; azimuth clockwise from north. Equirectangular
    maps follow the Blender / three.js convention (width = 2·height, row 0 is the zenith,
    u = 0.25 north, 0.5 east, 0.75 south).

    Errors are `application/problem+json` (RFC 9457) with `type`, `title`, `status`,
    `detail` (which names the field and the rule it broke) and, where there is one, `field`:

    | status | type | when |
    |---|---|---|
    | 400 | `urn:skyserve:problem:malformed` | the body is not JSON (syntax error, truncated, trailing data) or the query string cannot be read |
    | 413 | `urn:skyserve:problem:too-large` | the body is over `--max-body-bytes`, or `width` is over `--max-width` (default 4096, i.e. 4096×2048) |
    | 415 | `urn:skyserve:problem:unsupported-media-type` | a JSON body sent without `Content-Type: application/json` |
    | 422 | `urn:skyserve:problem:invalid` | well-formed, but a field is missing, unknown, of the wrong type, not finite (`1e999`), or out of its range |
    | 404 | `urn:skyserve:problem:not-found` | no such route |
    | 405 | `urn:skyserve:problem:method-not-allowed` | the route does not answer that method |
    | 503 | `urn:skyserve:problem:busy` | every worker is busy and the wait queue (`--queue`) is full, the connection cap is reached, or (maps) the images held by answers not yet read would pass `--flight-bytes`; see `Retry-After` |
    | 503 | `urn:skyserve:problem:timeout` | the request took longer than `--request-timeout` (default 30 s); a LUT build it started goes on and is cached, so a retry (`Retry-After`) may find it ready |
    | 500 | `urn:skyserve:problem:internal` | a fault of the server itself; never caused by what a client sent |

    Every answer carries `Server: skyserve/VERSION`. JSON answers (`application/json`,
    `application/problem+json`) are compressed with gzip or br when the request's
    `Accept-Encoding` asks for it (`Content-Encoding` and `Vary: accept-encoding` say so);
    maps (EXR, HDR, PNG) never are. CORS: any origin may `GET` and `POST` (preflight
    `OPTIONS` is answered with `Access-Control-Allow-Origin: *`, `-Methods: GET,POST`,
    `-Headers: content-type,if-none-match`), unless `--cors-origin ORIGIN` names the one
    origin allowed; the `ETag` and `X-Sky-*` headers are exposed to scripts.
  license:
    name: MIT OR Apache-2.0
servers:
  - url: http://127.0.0.1:8080
    description: "`skyserve serve` with its default address"
tags:
  - name: operations
  - name: sky
  - name: medium
paths:
  /healthz:
    get:
      tags: [operations]
      operationId: healthz
      summary: Liveness.
      responses:
        "200":
          description: The service is up.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties:
                  status:
                    type: string
                    const: ok
  /metrics:
    get:
      tags: [operations]
      operationId: metrics
      summary: Prometheus metrics (OpenMetrics text exposition 1.0.0).
      description: |
        `skyserve_http_requests_total{method,route,status}`,
        `skyserve_http_request_duration_seconds{method,route}` (histogram),
        `skyserve_lut_cache_hits_total`, `skyserve_lut_cache_misses_total`,
        `skyserve_lut_cache_coalesced_total` (misses that joined a build already running),
        `skyserve_lut_cache_evictions_total`, `skyserve_lut_cache_not_kept_total`,
        `skyserve_lut_cache_bytes`, `skyserve_lut_cache_capacity_bytes`,
        `skyserve_lut_cache_entries`, `skyserve_lut_builds_total`,
        `skyserve_lut_build_seconds` (histogram), `skyserve_lut_builds_in_flight`,
        `skyserve_workers`, `skyserve_work_queue_capacity`, `skyserve_work_running`,
        `skyserve_work_queued`, `skyserve_work_rejected_total`.
      responses:
        "200":
          description: The metrics.
          content:
            application/openmetrics-text:
              schema:
                type: string
  /v1/version:
    get:
      tags: [operations]
      operationId: version
      summary: What build is serving (the same as `skyserve --version`).
      responses:
        "200":
          description: The crate version, the commit built and the table format version.
          content:
            application/json:
              schema:
                type: object
                required: [name, version, git_commit, table_format_version]
                properties:
                  name: {type: string, const: skyserve}
                  version: {type: string, description: "The crate version, as in the `Server` header (`skyserve/0.1.0`).", examples: ["0.1.0"]}
                  git_commit: {type: string, description: "Short hash of the commit built, or `unknown` when built without git or `.git`.", examples: ["87fae4e"]}
                  table_format_version: {type: integer, description: "Raised when the LUT tables or the answers computed from them change on purpose.", examples: [7]}
  /v1/presets:
    get:
      tags: [sky]
      operationId: presets
      summary: The named atmospheres with their full parameters.
      responses:
        "200":
          description: Every preset, in a fixed order.
          content:
            application/json:
              schema:
                type: object
                required: [presets]
                properties:
                  presets:
                    type: array
                    items:
                      type: object
                      required: [name, atmosphere]
                      properties:
                        name:
                          type: string
                          enum: [earth, earth-hazy, rayleigh-only, earth-spectral, earth-rgb]
                        atmosphere:
                          $ref: "#/components/schemas/AtmosphereParams"
  /v1/luts:
    post:
      tags: [sky]
      operationId: buildLuts
      summary: Build (or find in the cache) the LUT set of an atmosphere.
      description: |
        Answers once the set is ready. Concurrent requests for the same set share one build.
        A `scene` request is answered by the full-domain set when that one is cached or
        being built. Every scene request (radiance, maps) at an altitude whose `altitude` set
        is cached or being built is answered by that set.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/LutRequest"
            example:
              atmosphere: {preset: earth-hazy}
              quality: draft
      responses:
        "200":
          description: The set, built or found.
          headers:
            X-Sky-Cache:
              $ref: "#/components/headers/X-Sky-Cache"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/LutAnswer"
        "400":
          $ref: "#/components/responses/Malformed"
        "413":
          $ref: "#/components/responses/TooLarge"
        "415":
          $ref: "#/components/responses/UnsupportedMediaType"
        "422":
          $ref: "#/components/responses/Invalid"
        "503":
          $ref: "#/components/responses/Busy"
  /v1/radiance:
    post:
      tags: [sky]
      operationId: radiance
      summary: Sky radiance (or luminance) for view directions, one sun, one observer.
      description: |
        The same request as `skyserve radiance`. Requests with up to 1024 views are answered
        on the event loop; larger ones go through the worker pool (and may get 503).
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/RadianceRequest"
            example:
              atmosphere: {preset: earth}
              observer: {altitude_m: 0}
              sun: {zenith_deg: 60, azimuth_deg: 90}
              views:
                - {zenith_deg: 0}
                - {zenith_deg: 80, azimuth_deg: 270}
              units: luminance
      responses:
        "200":
          description: One row of values per view.
          headers:
            X-Sky-Cache:
              $ref: "#/components/headers/X-Sky-Cache"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/RadianceAnswer"
        "400":
          $ref: "#/components/responses/Malformed"
        "413":
          $ref: "#/components/responses/TooLarge"
        "415":
          $ref: "#/components/responses/UnsupportedMediaType"
        "422":
          $ref: "#/components/responses/Invalid"
        "503":
          $ref: "#/components/responses/Busy"
  /v1/transmittance:
    post:
      tags: [medium]
      operationId: transmittance
      summary: Transmittance of the atmosphere along view rays (the medium a ray tracer's fog needs).
      description: |
        `T = exp(−Σ σ_k N_k)` per wavelength, `N_k` the column density of each medium between
        the observer and the ground, the top of the atmosphere, or `distance_m` along the ray.
        Only the transmittance table is built (the plan lists the scattering tables as
        skipped); a cached full set answers too, with the same table.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/TransmittanceRequest"
            example:
              atmosphere: {preset: earth}
              observer: {altitude_m: 0}
              views:
                - {zenith_deg: 0}
                - {zenith_deg: 89, azimuth_deg: 90}
              distance_m: 10000
      responses:
        "200":
          description: One row of transmittances per view.
          headers:
            X-Sky-Cache:
              $ref: "#/components/headers/X-Sky-Cache"
            X-Sky-Plan:
              $ref: "#/components/headers/X-Sky-Plan"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/TransmittanceAnswer"
        "400":
          $ref: "#/components/responses/Malformed"
        "413":
          $ref: "#/components/responses/TooLarge"
        "415":
          $ref: "#/components/responses/UnsupportedMediaType"
        "422":
          $ref: "#/components/responses/Invalid"
        "503":
          $ref: "#/components/responses/Busy"
  /v1/envmap:
    get:
      tags: [sky]
      operationId: envmapGet
      summary: An environment map (equirect, cube map, cross or GGX chain) for a preset atmosphere.
      description: |
        The query names the same scene as the body of `POST /v1/envmap`, with a preset
        atmosphere. Unknown or repeated parameters are refused (422). Errors name the query
        parameter (`sun_zenith_deg`, not `sun.zenith_deg`).

        `HEAD` answers the map's `Content-Type`, `ETag`, `Cache-Control` and
        `Content-Disposition` from the request alone — no LUT set is found or built and nothing
        is baked, so there is no `Content-Length` and no `X-Sky-*` header; an `If-None-Match`
        that matches is 304 as for GET. Every other GET route answers HEAD with its GET's
        headers and no body.

        Layouts (`layout`, the same in the POST body): `equirect` (default; width × width/2);
        `cubemap`: six faces of `face_size`² texels baked per texel direction from the sky
        (not resampled), as one multi-part OpenEXR with parts `px nx py ny pz nz` in that
        order, OpenGL / glTF orientation (row 0 at the top; in the design frame +X east, +Y
        up, −Z north):

        | part | looks | right | up |
        |---|---|---|---|
        | px | +X (east) | −Z (north) | +Y |
        | nx | −X (west) | +Z (south) | +Y |
        | py | +Y (up) | +X (east) | −Z (north) |
        | ny | −Y (down) | +X (east) | +Z (south) |
        | pz | +Z (south) | +X (east) | +Y |
        | nz | −Z (north) | −X (west) | +Y |

        `cross`: the same faces as a horizontal cross, 4·face_size × 3·face_size (+Y above
        +Z; −X, +Z, +X, −Z across; −Y below +Z; the rest black), in any format.
        `prefilter=ggx` (implies `cubemap`): the split-sum specular chain, `mips` levels, level
        k `face_size >> k` wide holding the sky convolved with the GGX lobe of roughness
        k/(mips − 1) (α = roughness², importance sampled with N = V = R, 128 samples per texel,
        filtered importance sampling); level 0 is the plain cube map. Parts `px_m0 … nz_m0,
        px_m1 …`.

        The `Content-Disposition` file name says what the sky is:
        `earth_sun60_az90_0m.exr` (preset or `custom`, sun zenith and azimuth to 0.1°,
        altitude), plus `_cubemap256`, `_cross256` or `_ggx256x6`.
      parameters:
        - name: preset
          in: query
          description: A preset name (see `GET /v1/presets`).
          schema: {type: string, enum: [earth, earth-hazy, rayleigh-only, earth-spectral, earth-rgb], default: earth}
        - name: sun_zenith_deg
          in: query
          description: Sun zenith angle, degrees, in [0, 180] (beyond 90 the sun is below the horizon). Required unless the sun is given by `latitude_deg`, `longitude_deg` and `time` (not both).
          schema: {type: number, minimum: 0, maximum: 180}
        - name: sun_azimuth_deg
          in: query
          description: Sun azimuth, degrees clockwise from north.
          schema: {type: number, default: 0}
        - name: altitude_m
          in: query
          description: Observer altitude above the ground, m, in [0, 100 top radii].
          schema: {type: number, minimum: 0, default: 0}
        - name: width
          in: query
          description: Width in pixels (height is width / 2); even and at least 8 (an odd or smaller width is 422); over `--max-width` is 413.
          schema: {type: integer, minimum: 8, maximum: 9007199254740992, multipleOf: 2, default: 1024}
        - name: format
          in: query
          schema: {$ref: "#/components/schemas/Format"}
        - name: quality
          in: query
          schema: {$ref: "#/components/schemas/Quality"}
        - name: units
          in: query
          description: Pixel units; `radiance` shows the channels at 680, 550 and 440 nm as red, green and blue (an atmosphere's own three wavelengths when it has exactly three).
          schema: {$ref: "#/components/schemas/Units", default: luminance}
        - name: exposure
          in: query
          description: Linear exposure before tone mapping (PNG only); > 0. Default 1/8000 for luminance, 8 for radiance.
          schema: {type: number, exclusiveMinimum: 0}
        - name: sun_disc
          in: query
          description: Draw the sun's disc (`true`/`false`, `1`/`0`).
          schema: {type: boolean, default: false}
        - name: max_orders
          in: query
          description: Cap on scattering orders, 1–32 (1 = single scattering; 32 is the service's cost limit). Absent, orders are added until the tolerance is met.
          schema: {type: integer, minimum: 1, maximum: 32}
        - name: tolerance
          in: query
          description: Relative tolerance of the order loop, in [1e-6, 1) (1e-6 is the service's cost limit).
          schema: {type: number, minimum: 0.000001, exclusiveMaximum: 1, default: 0.001}
        - $ref: "#/components/parameters/Layout"
        - $ref: "#/components/parameters/FaceSize"
        - $ref: "#/components/parameters/Prefilter"
        - $ref: "#/components/parameters/Mips"
        - $ref: "#/components/parameters/Compression"
        - $ref: "#/components/parameters/Half"
        - $ref: "#/components/parameters/LatitudeDeg"
        - $ref: "#/components/parameters/LongitudeDeg"
        - $ref: "#/components/parameters/Time"
        - $ref: "#/components/parameters/ElevationM"
        - name: If-None-Match
          in: header
          description: An ETag from an earlier answer; a match answers 304 without any work.
          schema: {type: string}
      responses:
        "200":
          $ref: "#/components/responses/Image"
        "304":
          $ref: "#/components/responses/NotModified"
        "400":
          $ref: "#/components/responses/Malformed"
        "413":
          $ref: "#/components/responses/TooLarge"
        "422":
          $ref: "#/components/responses/Invalid"
        "503":
          $ref: "#/components/responses/Busy"
    post:
      tags: [sky]
      operationId: envmapPost
      summary: An equirectangular environment map for any atmosphere (JSON body).
      description: The same request as `skyserve render`; the same scene as a GET gives the same bytes and ETag.
      parameters:
        - name: If-None-Match
          in: header
          description: An ETag from an earlier answer; a match answers 304 without any work.
          schema: {type: string}
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/EnvmapRequest"
            example:
              atmosphere: {preset: earth}
              observer: {altitude_m: 0}
              sun: {zenith_deg: 60, azimuth_deg: 90}
              width: 1024
              format: exr
      responses:
        "200":
          $ref: "#/components/responses/Image"
        "304":
          $ref: "#/components/responses/NotModified"
        "400":
          $ref: "#/components/responses/Malformed"
        "413":
          $ref: "#/components/responses/TooLarge"
        "415":
          $ref: "#/components/responses/UnsupportedMediaType"
        "422":
          $ref: "#/components/responses/Invalid"
        "503":
          $ref: "#/components/responses/Busy"
  /v1/irradiance:
    get:
      tags: [sky]
      operationId: irradianceGet
      summary: The sky's irradiance SH, the sun as a directional light, and the horizontal irradiance (query).
      description: The scene of `GET /v1/envmap`'s query parameters (its image parameters are accepted and change nothing), plus `convolve`.
      parameters:
        - {name: preset, in: query, schema: {type: string, enum: [earth, earth-hazy, rayleigh-only, earth-spectral, earth-rgb], default: earth}}
        - {name: sun_zenith_deg, in: query, schema: {type: number, minimum: 0, maximum: 180}, description: "Required unless latitude_deg, longitude_deg and time are given."}
        - {name: sun_azimuth_deg, in: query, schema: {type: number, default: 0}}
        - {name: altitude_m, in: query, schema: {type: number, minimum: 0, default: 0}}
        - {name: quality, in: query, schema: {$ref: "#/components/schemas/Quality"}}
        - {name: units, in: query, schema: {$ref: "#/components/schemas/Units", default: luminance}}
        - {name: max_orders, in: query, schema: {type: integer, minimum: 1, maximum: 32}}
        - {name: tolerance, in: query, schema: {type: number, minimum: 0.000001, exclusiveMaximum: 1}}
        - {name: convolve, in: query, schema: {type: boolean, default: false}}
        - $ref: "#/components/parameters/LatitudeDeg"
        - $ref: "#/components/parameters/LongitudeDeg"
        - $ref: "#/components/parameters/Time"
        - $ref: "#/components/parameters/ElevationM"
      responses:
        "200":
          description: The integrals.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/IrradianceAnswer"}
        "400":
          $ref: "#/components/responses/Malformed"
        "422":
          $ref: "#/components/responses/Invalid"
        "503":
          $ref: "#/components/responses/Busy"
    post:
      tags: [sky]
      operationId: irradiancePost
      summary: The same for any atmosphere (JSON body).
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/IrradianceRequest"}
            example:
              atmosphere: {preset: earth}
              sun: {latitude_deg: 48.21, longitude_deg: 16.37, time: "2025-06-21T18:30:00+02:00"}
              convolve: true
      responses:
        "200":
          description: The integrals.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/IrradianceAnswer"}
        "400":
          $ref: "#/components/responses/Malformed"
        "415":
          $ref: "#/components/responses/UnsupportedMediaType"
        "422":
          $ref: "#/components/responses/Invalid"
        "503":
          $ref: "#/components/responses/Busy"
  /v1/sun:
    get:
      tags: [sky]
      operationId: sunPosition
      summary: The sun's position at a place and time (NREL SPA, ±0.0003°).
      description: |
        Both the geometric topocentric position (no refraction: the one scene requests with a
        place and time use, since the sky model bends no ray) and the apparent one (SPA's
        standard refraction for the given pressure and temperature), in the design frame:
        zenith from +Y, azimuth clockwise from north.
      parameters:
        - {name: latitude_deg, in: query, required: true, schema: {type: number, minimum: -90, maximum: 90}}
        - {name: longitude_deg, in: query, required: true, schema: {type: number, minimum: -180, maximum: 180}}
        - $ref: "#/components/parameters/Time"
        - $ref: "#/components/parameters/ElevationM"
        - {name: pressure_mbar, in: query, schema: {type: number, minimum: 1, maximum: 2000, default: 1013.25}, description: "For the apparent position's refraction."}
        - {name: temperature_c, in: query, schema: {type: number, minimum: -100, maximum: 100, default: 15}}
        - {name: delta_t_s, in: query, schema: {type: number, minimum: -10000, maximum: 100000}, description: "TT − UT1, s; absent: estimated from the date."}
      responses:
        "200":
          description: The position.
          content:
            application/json:
              schema:
                type: object
                required: [geometric, apparent, delta_t_s, direction, above_horizon, algorithm]
                properties:
                  geometric: {$ref: "#/components/schemas/SunAngles"}
                  apparent: {$ref: "#/components/schemas/SunAngles"}
                  delta_t_s: {type: number}
                  direction: {type: array, items: {type: number}, description: "Unit vector toward the geometric sun, design frame."}
                  above_horizon: {type: boolean}
                  algorithm: {type: string}
        "422":
          $ref: "#/components/responses/Invalid"
  /:
    get:
      tags: [operations]
      operationId: preview
      summary: "The preview page (HTML, compiled in): sliders for the sun (or a place and time), altitude, preset, exposure and layout; the PNG preview and download links."
      description: "The controls are mirrored in the URL hash (`#elevation=5&azimuth=90&preset=earth&layout=cross&...`)."
      responses:
        "200":
          description: The page.
          content:
            text/html:
              schema: {type: string}
  /examples/threejs/:
    get:
      tags: [operations]
      operationId: exampleThreejs
      summary: A three.js page lighting a glossy sphere with the service's maps (three.js from a CDN).
      responses:
        "200":
          description: The page.
          content:
            text/html:
              schema: {type: string}
  /v1/medium:
    post:
      tags: [medium]
      operationId: medium
      summary: The atmosphere's coefficients at altitudes, and its analytic form, for a path tracer.
      description: |
        Per altitude and wavelength: Rayleigh and Mie scattering, Mie and ozone absorption,
        total absorption and extinction, m⁻¹ (`σ(h) = β · d(h)` for each medium; 0 above the
        top of the atmosphere); the phase functions (Rayleigh; Cornette–Shanks with `mie_g`);
        the atmosphere object itself (base coefficients and profiles) and the planet's radii,
        so that a renderer can place the sphere and evaluate the medium anywhere. Nothing is
        built.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/MediumRequest"
            example:
              atmosphere: {preset: earth}
              altitudes_m: [0, 1000, 10000]
      responses:
        "200":
          description: The coefficients at each altitude.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/MediumAnswer"
        "400":
          $ref: "#/components/responses/Malformed"
        "413":
          $ref: "#/components/responses/TooLarge"
        "415":
          $ref: "#/components/responses/UnsupportedMediaType"
        "422":
          $ref: "#/components/responses/Invalid"
  /v1/segments:
    post:
      tags: [medium]
      operationId: segments
      summary: Aerial perspective between the observer and points along views.
      description: |
        For each segment (a view direction and a length from the observer, at most 100 000
        per request): the transmittance along it, the light scattered into the view between
        the observer and the end point (every order, phase functions applied; no light of a
        surface at the end), and the sun's transmittance and visibility at the end point —
        the light that reaches an object there is `sun_transmittance × solar irradiance`.
        A segment that starts in space begins where its view enters the atmosphere; one longer
        than its view's path stops at the ground (`end_on_ground`) or, past the top, collects
        nothing more, so a segment out of the atmosphere holds the sky's radiance along its
        view. Single scattering, a haze's forward lobe and the transfer series are summed over
        the segment's own pieces (no cancellation for short segments); the full set's orders
        ≥ 2 take `L(x) − T(x→y) L(y)`. Answered from the full set of the atmosphere (built
        once, then cached; the prewarmed `earth` is ready at start). Errors:
        docs/accuracy.md, "Aerial perspective".
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/SegmentsRequest"
            example:
              atmosphere: {preset: earth-hazy}
              observer: {altitude_m: 2}
              sun: {zenith_deg: 60, azimuth_deg: 90}
              segments:
                - {zenith_deg: 90, azimuth_deg: 0, distance_m: 5000}
                - {zenith_deg: 85, azimuth_deg: 90, distance_m: 30000}
      responses:
        "200":
          description: One entry per segment.
          headers:
            X-Sky-Cache:
              $ref: "#/components/headers/X-Sky-Cache"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/SegmentsAnswer"
        "400":
          $ref: "#/components/responses/Malformed"
        "413":
          $ref: "#/components/responses/TooLarge"
        "415":
          $ref: "#/components/responses/UnsupportedMediaType"
        "422":
          $ref: "#/components/responses/Invalid"
        "503":
          $ref: "#/components/responses/Busy"
  /v1/aerial-volume:
    post:
      tags: [medium]
      operationId: aerialVolume
      summary: A froxel volume of aerial perspective for one camera (W × H × D, default 32³).
      description: |
        Each froxel (i, j, k) holds the segment from the camera along the view through pixel
        (i, j) (row 0 at the top of the image) to the far end of slice k, at depth
        `near + (far − near) ((k + 1)/D)²`: the in-scattered light (per wavelength, or r, g, b
        in luminance units) then the transmittance per wavelength. The body is a little-endian
        u32 (the header's length in bytes), the header (JSON: size, layout, channels, slice
        depths, camera), then `W·H·D·C` little-endian f32 at
        `index = ((k·H + j)·W + i)·C + c`. The camera's right is `forward × up` with up the
        zenith (east when looking straight up or down), then turned by `roll_deg`.
        Each view is integrated once and its depths read as running sums: a froxel differs
        from `/v1/segments` of the same view and depth by the pieces' placement alone (below
        0.4 % for `earth`, 2 % for `earth-hazy`). The tables are decided from the request,
        as a map's: the prewarmed preset at the default options is answered from its full
        set, every other atmosphere from the camera's own scene set (`X-Sky-Plan` says which),
        whose orders ≥ 2 may be the transfer series' (docs/accuracy.md, "Aerial perspective").
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/AerialVolumeRequest"
            example:
              atmosphere: {preset: earth}
              observer: {altitude_m: 2}
              sun: {zenith_deg: 80, azimuth_deg: 90}
              camera: {forward: {zenith_deg: 88, azimuth_deg: 90}, fov_y_deg: 60}
              size: [32, 32, 32]
              near_m: 10
              far_m: 100000
      responses:
        "200":
          description: The header and the samples.
          headers:
            X-Sky-Cache:
              $ref: "#/components/headers/X-Sky-Cache"
            X-Sky-Plan:
              $ref: "#/components/headers/X-Sky-Plan"
          content:
            application/octet-stream:
              schema: {type: string, format: binary}
        "400":
          $ref: "#/components/responses/Malformed"
        "413":
          $ref: "#/components/responses/TooLarge"
        "415":
          $ref: "#/components/responses/UnsupportedMediaType"
        "422":
          $ref: "#/components/responses/Invalid"
        "503":
          $ref: "#/components/responses/Busy"
components:
  parameters:
    Layout:
      name: layout
      in: query
      description: "`equirect` (default), `cubemap` (multi-part EXR, exr only) or `cross` (any format). See the description."
      schema: {type: string, enum: [equirect, cubemap, cross], default: equirect}
    FaceSize:
      name: face_size
      in: query
      description: Texels along a cube face's edge (cube layouts only), at least 4; over `--max-width`/4 is 413.
      schema: {type: integer, minimum: 4, maximum: 9007199254740992, default: 256}
    Prefilter:
      name: prefilter
      in: query
      description: "`ggx`: the cube map's split-sum specular mip chain (implies `layout=cubemap`)."
      schema: {type: string, enum: [ggx]}
    Mips:
      name: mips
      in: query
      description: Levels of the GGX chain (with `prefilter` only), 1 to log2(face_size) + 1.
      schema: {type: integer, minimum: 1, maximum: 64, default: 6}
    Compression:
      name: compression
      in: query
      description: "EXR only: `none` (default; fastest to write and read), `zip` (lossless, 16-line blocks) or `piz` (lossless wavelet). A 1024×512 sky: 6.3 MB f32 uncompressed, 3.3 MB zip, 2.7 MB piz; with `half`: 3.2 MB, 164 kB zip, 446 kB piz. Any other format is 422."
      schema: {type: string, enum: [none, zip, piz], default: none}
    Half:
      name: half
      in: query
      description: "EXR only: half-float samples (11-bit mantissa, relative error ≤ 2⁻¹¹; largest 65504) instead of f32. Any other format is 422."
      schema: {type: boolean, default: false}
    LatitudeDeg:
      name: latitude_deg
      in: query
      description: "The sun from a place and time (with `longitude_deg` and `time`, instead of `sun_zenith_deg`/`sun_azimuth_deg`): latitude, degrees north."
      schema: {type: number, minimum: -90, maximum: 90}
    LongitudeDeg:
      name: longitude_deg
      in: query
      description: Longitude, degrees east.
      schema: {type: number, minimum: -180, maximum: 180}
    Time:
      name: time
      in: query
      description: "RFC 3339 with its offset (`2003-10-17T12:30:30-07:00`; write `+` as `%2B`)."
      schema: {type: string, format: date-time}
    ElevationM:
      name: elevation_m
      in: query
      description: Height of the place above sea level, m (SPA's parallax), default 0.
      schema: {type: number, minimum: -500, maximum: 10000, default: 0}
  headers:
    X-Sky-Plan:
      description: "What the LUT plan built and skipped: `built=a,b; skipped=c`."
      schema: {type: string}
    X-Sky-Cache:
      description: Whether the LUT set was in the cache (`hit`) or had to be built (`miss`, also when joining a build already running).
      schema: {type: string, enum: [hit, miss]}
    ETag:
      description: A strong validator computed from the canonical request (atmosphere key, exact numbers, options, format).
      schema: {type: string}
    Cache-Control:
      description: "`public, max-age=86400`: the same request always gives the same bytes."
      schema: {type: string}
  responses:
    Image:
      description: The map. The same request always gives the same bytes.
      headers:
        ETag:
          $ref: "#/components/headers/ETag"
        Cache-Control:
          $ref: "#/components/headers/Cache-Control"
        X-Sky-Cache:
          $ref: "#/components/headers/X-Sky-Cache"
        X-Sky-Plan:
          description: "What the LUT plan built and skipped: `built=a,b; skipped=c`."
          schema: {type: string}
        X-Sky-Orders:
          description: Scattering orders computed.
          schema: {type: integer}
        X-Sky-Build-Ms:
          description: Time this request spent building (or waiting for) the LUT set, ms; 0 on a hit.
          schema: {type: number}
        X-Sky-Original-Build-Ms:
          description: Wall time of the LUT set's own build, ms, whichever request started it (the same on a hit).
          schema: {type: number}
        X-Sky-Bake-Ms:
          description: Wall time of baking this map, ms.
          schema: {type: number}
        X-Sky-Encode-Ms:
          description: Wall time of encoding this map, ms.
          schema: {type: number}
      content:
        image/x-exr:
          schema: {type: string, contentMediaType: image/x-exr}
        image/vnd.radiance:
          schema: {type: string, contentMediaType: image/vnd.radiance}
        image/png:
          schema: {type: string, contentMediaType: image/png}
    NotModified:
      description: "`If-None-Match` matched the ETag; no body."
      headers:
        ETag:
          $ref: "#/components/headers/ETag"
        Cache-Control:
          $ref: "#/components/headers/Cache-Control"
    Malformed:
      description: The body is not JSON, or the query string cannot be read.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example:
            type: urn:skyserve:problem:malformed
            title: Malformed request
            status: 400
            detail: "malformed JSON: sun: EOF while parsing an object at line 1 column 23"
    Invalid:
      description: A field is missing, unknown, of the wrong type, not finite, or breaks a rule.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example:
            type: urn:skyserve:problem:invalid
            title: Invalid request
            status: 422
            detail: "sun.zenith_deg: must be in [0, 180], is 200"
            field: sun.zenith_deg
    TooLarge:
      description: The body, or the image asked for, is over the configured limit.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example:
            type: urn:skyserve:problem:too-large
            title: Request too large
            status: 413
            detail: "width: 1000000000 is larger than the limit of 4096 (4096×2048)"
            field: width
    UnsupportedMediaType:
      description: The body was not sent as `application/json`.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    Busy:
      description: Every worker is busy and the wait queue is full, or the request took longer than `--request-timeout` (`urn:skyserve:problem:timeout`).
      headers:
        Retry-After:
          description: Seconds to wait before trying again.
          schema: {type: integer}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
  schemas:
    Problem:
      type: object
      required: [type, title, status, detail]
      properties:
        type: {type: string, description: "A URN naming the kind of problem (see the table above)."}
        title: {type: string}
        status: {type: integer}
        detail: {type: string, description: "The field and the rule it broke, in words."}
        field: {type: string, description: "The request field concerned (`sun.zenith_deg`, `views[3].zenith_deg`, `width`), where there is one."}
    Quality:
      type: string
      enum: [draft, balanced, high]
      default: balanced
      description: Table sizes and sample counts (draft ≈ 0.2 s, balanced ≈ 1.5 s, high ≈ 10 s to build on 2 cores).
    Units:
      type: string
      enum: [radiance, luminance]
      description: "`radiance`: spectral radiance at each wavelength, W·m⁻²·sr⁻¹·nm⁻¹; `luminance`: linear sRGB with Y in cd/m²."
    Format:
      type: string
      enum: [exr, hdr, png]
      default: exr
      description: "`exr` (f32 RGB, image/x-exr), `hdr` (Radiance RGBE, image/vnd.radiance), `png` (8-bit sRGB, tone-mapped preview)."
    Observer:
      type: object
      additionalProperties: false
      properties:
        altitude_m:
          type: number
          minimum: 0
          default: 0
          description: Height above the ground sphere, m (up to 100 top radii).
    Angles:
      type: object
      additionalProperties: false
      required: [zenith_deg]
      properties:
        zenith_deg: {type: number, minimum: 0, maximum: 180}
        azimuth_deg: {type: number, default: 0, description: "Degrees clockwise from north."}
    PresetRef:
      type: object
      additionalProperties: false
      required: [preset]
      properties:
        preset: {type: string, enum: [earth, earth-hazy, rayleigh-only, earth-spectral, earth-rgb], description: "A name from `GET /v1/presets`."}
    AtmosphereSpec:
      description: 'A preset by name, or a complete atmosphere. Default `{"preset": "earth"}`.'
      oneOf:
        - $ref: "#/components/schemas/PresetRef"
        - $ref: "#/components/schemas/AtmosphereParams"
    AtmosphereParams:
      type: object
      additionalProperties: false
      description: Every per-wavelength array holds one value per entry of `wavelengths_nm`.
      required: [bottom_radius_m, top_radius_m, wavelengths_nm, solar_irradiance, sun_angular_radius_rad, ground_albedo]
      properties:
        bottom_radius_m: {type: number, exclusiveMinimum: 0}
        top_radius_m: {type: number, description: "> bottom_radius_m, ≤ 1e9."}
        wavelengths_nm:
          type: array
          minItems: 1
          maxItems: 64
          items: {type: number, minimum: 360, maximum: 830}
          description: No two alike.
        solar_irradiance:
          type: array
          items: {type: number, minimum: 0, maximum: 1000000}
          description: Extraterrestrial spectral irradiance, W·m⁻²·nm⁻¹.
        sun_angular_radius_rad: {type: number, minimum: 0, maximum: 0.2}
        ground_albedo:
          type: array
          items: {type: number, minimum: 0, maximum: 1}
        rayleigh:
          type: object
          additionalProperties: false
          required: [scattering_per_m, scale_height_m]
          properties:
            scattering_per_m: {type: array, items: {type: number, minimum: 0, maximum: 1}}
            scale_height_m: {type: number, exclusiveMinimum: 0}
        mie:
          type: object
          additionalProperties: false
          required: [scattering_per_m, extinction_per_m, scale_height_m, g]
          properties:
            scattering_per_m: {type: array, items: {type: number, minimum: 0, maximum: 1}, description: "≤ extinction_per_m."}
            extinction_per_m: {type: array, items: {type: number, minimum: 0, maximum: 1}}
            scale_height_m: {type: number, exclusiveMinimum: 0}
            g: {type: number, exclusiveMinimum: -1, exclusiveMaximum: 1, description: "Cornette–Shanks asymmetry."}
        ozone:
          type: object
          additionalProperties: false
          required: [absorption_per_m, peak_altitude_m, half_width_m]
          properties:
            absorption_per_m: {type: array, items: {type: number, minimum: 0, maximum: 1}}
            peak_altitude_m: {type: number}
            half_width_m: {type: number, exclusiveMinimum: 0}
    LutRequest:
      type: object
      additionalProperties: false
      properties:
        atmosphere: {$ref: "#/components/schemas/AtmosphereSpec"}
        quality: {$ref: "#/components/schemas/Quality"}
        tolerance: {type: number, minimum: 0.000001, exclusiveMaximum: 1, default: 0.001, description: "Relative tolerance of the order loop; at least 1e-6 (the cost limit)."}
        max_orders: {type: integer, minimum: 1, maximum: 32, description: "Cap on scattering orders (1 = single scattering); at most 32 on this service (the cost limit)."}
        domain:
          type: string
          enum: [full, scene, altitude]
          default: full
          description: "`full`: every altitude and sun angle. `scene`: one observer and one sun (`sun` required, `observer` optional). `altitude`: one observer and every sun, for a sweep of sun positions (`observer`, no `sun`): a thin sky gets the transfer table over every sun angle and each view is integrated when asked, any other sky the full set (the plan says so). `observer` and `sun` are not allowed with `full`."
        observer: {$ref: "#/components/schemas/Observer"}
        sun: {$ref: "#/components/schemas/Sun"}
    LutAnswer:
      type: object
      required: [id, quality, domain, orders_computed, converged, orders, plan, bytes, build_ms, timing_ms, cache, kept]
      properties:
        id: {type: string, description: "A stable identifier of the set: 32 hex digits of its cache key."}
        quality: {$ref: "#/components/schemas/Quality"}
        domain: {type: string, enum: [full, scene, altitude], description: "The domain of the set served."}
        scene:
          type: object
          description: Present when `domain` is `scene` or `altitude` (no `mu_s` then).
          properties:
            observer_radius_m: {type: number}
            mu_s: {type: number}
        orders_computed: {type: integer}
        converged: {type: boolean}
        orders: {$ref: "#/components/schemas/OrderReport"}
        plan: {$ref: "#/components/schemas/Plan"}
        bytes: {type: integer, description: "Memory held by the tables."}
        build_ms: {type: number, description: "Wall time of the set's build (the original one on a hit)."}
        timing_ms: {$ref: "#/components/schemas/StageTimings"}
        cache: {type: string, enum: [hit, miss]}
        kept: {type: boolean, description: "Whether the set is in the cache now (false when larger than the whole cache)."}
    RadianceRequest:
      type: object
      additionalProperties: false
      required: [sun, views]
      properties:
        atmosphere: {$ref: "#/components/schemas/AtmosphereSpec"}
        observer: {$ref: "#/components/schemas/Observer"}
        sun: {$ref: "#/components/schemas/Sun"}
        views:
          type: array
          minItems: 1
          maxItems: 1048576
          items: {$ref: "#/components/schemas/Angles"}
        units: {$ref: "#/components/schemas/Units", default: radiance}
        quality: {$ref: "#/components/schemas/Quality"}
        max_orders: {type: integer, minimum: 1, maximum: 32, description: "Cap on scattering orders (1 = single scattering); at most 32 on this service (the cost limit)."}
        tolerance: {type: number, minimum: 0.000001, exclusiveMaximum: 1, default: 0.001, description: "Relative tolerance of the order loop; at least 1e-6 (the cost limit)."}
        include_sun_disc: {type: boolean, default: false}
    RadianceAnswer:
      type: object
      required: [radiance, units, wavelengths_nm, channels, orders_computed, converged, orders, plan, timing_ms, cache]
      properties:
        radiance:
          type: array
          description: One row per view, one column per entry of `channels`.
          items: {type: array, items: {type: number}}
        units: {$ref: "#/components/schemas/Units"}
        wavelengths_nm: {type: array, items: {type: number}}
        channels: {type: array, items: {type: string}, description: "`680nm`, … (radiance) or `r`, `g`, `b` (luminance)."}
        orders_computed: {type: integer}
        converged: {type: boolean}
        orders: {$ref: "#/components/schemas/OrderReport"}
        plan: {$ref: "#/components/schemas/Plan"}
        timing_ms:
          type: object
          properties:
            precompute: {type: number, description: "Time this request waited for its LUT set, ms (≈ 0 on a hit)."}
            query: {type: number}
            stages: {$ref: "#/components/schemas/StageTimings"}
        cache: {type: string, enum: [hit, miss]}
    TransmittanceRequest:
      type: object
      additionalProperties: false
      required: [views]
      properties:
        atmosphere: {$ref: "#/components/schemas/AtmosphereSpec"}
        observer: {$ref: "#/components/schemas/Observer"}
        views:
          type: array
          minItems: 1
          maxItems: 1048576
          items: {$ref: "#/components/schemas/Angles"}
        distance_m: {type: number, exclusiveMinimum: 0, description: "Length of each view's segment; absent: to the ground or out of the atmosphere."}
        quality: {$ref: "#/components/schemas/Quality"}
    TransmittanceAnswer:
      type: object
      required: [transmittance, wavelengths_nm, channels, plan, timing_ms, cache]
      properties:
        transmittance:
          type: array
          description: One row per view, one column per wavelength, each in [0, 1].
          items: {type: array, items: {type: number, minimum: 0, maximum: 1}}
        wavelengths_nm: {type: array, items: {type: number}}
        channels: {type: array, items: {type: string}}
        plan: {$ref: "#/components/schemas/Plan"}
        timing_ms:
          type: object
          properties:
            precompute: {type: number}
            query: {type: number}
        cache: {type: string, enum: [hit, miss]}
    MediumRequest:
      type: object
      additionalProperties: false
      required: [altitudes_m]
      properties:
        atmosphere: {$ref: "#/components/schemas/AtmosphereSpec"}
        altitudes_m:
          type: array
          minItems: 1
          maxItems: 10000
          items: {type: number, minimum: 0}
    MediumAnswer:
      type: object
      required: [wavelengths_nm, bottom_radius_m, top_radius_m, phase, atmosphere, altitudes]
      properties:
        wavelengths_nm: {type: array, items: {type: number}}
        bottom_radius_m: {type: number}
        top_radius_m: {type: number}
        phase:
          type: object
          properties:
            rayleigh: {type: string}
            mie: {type: string}
            mie_g: {type: number}
        atmosphere: {$ref: "#/components/schemas/AtmosphereParams"}
        altitudes:
          type: array
          items:
            type: object
            properties:
              altitude_m: {type: number}
              rayleigh_scattering: {type: array, items: {type: number}}
              mie_scattering: {type: array, items: {type: number}}
              mie_absorption: {type: array, items: {type: number}}
              ozone_absorption: {type: array, items: {type: number}}
              absorption: {type: array, items: {type: number}}
              extinction: {type: array, items: {type: number}}
    SegmentsRequest:
      type: object
      additionalProperties: false
      required: [sun, segments]
      properties:
        atmosphere: {$ref: "#/components/schemas/AtmosphereSpec"}
        observer: {$ref: "#/components/schemas/Observer"}
        sun: {$ref: "#/components/schemas/Sun"}
        segments:
          type: array
          minItems: 1
          maxItems: 100000
          items:
            type: object
            additionalProperties: false
            required: [zenith_deg, distance_m]
            properties:
              zenith_deg: {type: number, minimum: 0, maximum: 180}
              azimuth_deg: {type: number, default: 0}
              distance_m: {type: number, minimum: 0}
        units: {$ref: "#/components/schemas/Units", default: radiance}
        quality: {$ref: "#/components/schemas/Quality"}
        max_orders: {type: integer, minimum: 1, maximum: 32, description: "Cap on scattering orders (1 = single scattering); at most 32 on this service (the cost limit)."}
        tolerance: {type: number, minimum: 0.000001, exclusiveMaximum: 1, default: 0.001, description: "Relative tolerance of the order loop; at least 1e-6 (the cost limit)."}
    SegmentsAnswer:
      type: object
      required: [segments, units, wavelengths_nm, channels, orders, plan, timing_ms, cache]
      properties:
        segments:
          type: array
          items:
            type: object
            properties:
              transmittance: {type: array, items: {type: number}, description: "Per wavelength."}
              inscatter: {type: array, items: {type: number}, description: "Per entry of `channels`."}
              sun_transmittance: {type: array, items: {type: number}, description: "Per wavelength: T(end→sun) times the visible fraction of the disc."}
              sun_visible: {type: number, minimum: 0, maximum: 1}
              distance_m: {type: number}
              end_altitude_m: {type: number}
              end_on_ground: {type: boolean}
        units: {$ref: "#/components/schemas/Units"}
        wavelengths_nm: {type: array, items: {type: number}}
        channels: {type: array, items: {type: string}}
        orders: {$ref: "#/components/schemas/OrderReport"}
        plan: {$ref: "#/components/schemas/Plan"}
        timing_ms: {type: object}
        cache: {type: string, enum: [hit, miss]}
    AerialVolumeRequest:
      type: object
      additionalProperties: false
      required: [sun, camera]
      properties:
        atmosphere: {$ref: "#/components/schemas/AtmosphereSpec"}
        observer: {$ref: "#/components/schemas/Observer"}
        sun: {$ref: "#/components/schemas/Sun"}
        camera:
          type: object
          additionalProperties: false
          required: [forward]
          properties:
            forward: {$ref: "#/components/schemas/Angles"}
            roll_deg: {type: number, default: 0}
            fov_y_deg: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 180, default: 60}
        size:
          type: array
          items: {type: integer, minimum: 1, maximum: 2097152}
          minItems: 3
          maxItems: 3
          default: [32, 32, 32]
          description: "W, H, D; W·H·D ≤ 2097152."
        near_m: {type: number, exclusiveMinimum: 0, default: 10}
        far_m: {type: number, default: 100000}
        units: {$ref: "#/components/schemas/Units", default: radiance}
        quality: {$ref: "#/components/schemas/Quality"}
        max_orders: {type: integer, minimum: 1, maximum: 32, description: "Cap on scattering orders (1 = single scattering); at most 32 on this service (the cost limit)."}
        tolerance: {type: number, minimum: 0.000001, exclusiveMaximum: 1, default: 0.001, description: "Relative tolerance of the order loop; at least 1e-6 (the cost limit)."}
    EnvmapRequest:
      type: object
      additionalProperties: false
      required: [sun]
      properties:
        atmosphere: {$ref: "#/components/schemas/AtmosphereSpec"}
        observer: {$ref: "#/components/schemas/Observer"}
        sun: {$ref: "#/components/schemas/Sun"}
        width: {type: integer, minimum: 8, maximum: 9007199254740992, multipleOf: 2, default: 1024, description: "Height is width / 2; even and at least 8 (else 422); over `--max-width` is 413."}
        format: {$ref: "#/components/schemas/Format"}
        quality: {$ref: "#/components/schemas/Quality"}
        units: {$ref: "#/components/schemas/Units", default: luminance}
        exposure: {type: number, exclusiveMinimum: 0, description: "PNG only."}
        sun_disc: {type: boolean, default: false}
        max_orders: {type: integer, minimum: 1, maximum: 32, description: "Cap on scattering orders (1 = single scattering); at most 32 on this service (the cost limit)."}
        tolerance: {type: number, minimum: 0.000001, exclusiveMaximum: 1, default: 0.001, description: "Relative tolerance of the order loop; at least 1e-6 (the cost limit)."}
        layout: {type: string, enum: [equirect, cubemap, cross], default: equirect, description: "See `GET /v1/envmap`. `width` applies to `equirect` only."}
        face_size: {type: integer, minimum: 4, maximum: 9007199254740992, default: 256, description: "Cube layouts only; over `--max-width`/4 is 413."}
        prefilter: {type: string, enum: [ggx], description: "The GGX mip chain of the cube map (implies `layout: cubemap`; format exr)."}
        mips: {type: integer, minimum: 1, maximum: 64, default: 6, description: "With `prefilter` only; at most log2(face_size) + 1."}
        compression: {type: string, enum: [none, zip, piz], default: none, description: "EXR only (else 422): see `GET /v1/envmap`."}
        half: {type: boolean, default: false, description: "EXR only (else 422): half-float samples instead of f32."}
    SunPlace:
      type: object
      additionalProperties: false
      required: [latitude_deg, longitude_deg, time]
      description: "The sun from a place and a time: its geometric (unrefracted) topocentric position by NREL's SPA (Reda & Andreas 2004, ±0.0003°), ΔT estimated from the date. A sun below the horizon is a twilight or night sky."
      properties:
        latitude_deg: {type: number, minimum: -90, maximum: 90}
        longitude_deg: {type: number, minimum: -180, maximum: 180, description: "Degrees east."}
        time: {type: string, format: date-time, description: "RFC 3339 with its offset: `2003-10-17T12:30:30-07:00`, `2024-03-20T03:06:00Z`."}
        elevation_m: {type: number, minimum: -500, maximum: 10000, default: 0, description: "Height of the place above sea level (parallax)."}
    Sun:
      description: The sun as angles, or as a place and time.
      oneOf:
        - $ref: "#/components/schemas/Angles"
        - $ref: "#/components/schemas/SunPlace"
    SunAngles:
      type: object
      properties:
        zenith_deg: {type: number}
        azimuth_deg: {type: number, description: "Clockwise from north."}
        elevation_deg: {type: number, description: "90 − zenith; negative below the horizon."}
    IrradianceRequest:
      type: object
      additionalProperties: false
      required: [sun]
      properties:
        atmosphere: {$ref: "#/components/schemas/AtmosphereSpec"}
        observer: {$ref: "#/components/schemas/Observer"}
        sun: {$ref: "#/components/schemas/Sun"}
        quality: {$ref: "#/components/schemas/Quality"}
        units: {$ref: "#/components/schemas/Units", default: luminance}
        max_orders: {type: integer, minimum: 1, maximum: 32, description: "Cap on scattering orders (1 = single scattering); at most 32 on this service (the cost limit)."}
        tolerance: {type: number, minimum: 0.000001, exclusiveMaximum: 1, default: 0.001, description: "Relative tolerance of the order loop; at least 1e-6 (the cost limit)."}
        convolve: {type: boolean, default: false, description: "Multiply band l by π, 2π/3, π/4 (the clamped cosine): the coefficients then give irradiance."}
    IrradianceAnswer:
      type: object
      required: [units, wavelengths_nm, channels, sh_order, convolved, sh, sky_horizontal_irradiance, sh_truncation_bound, sun, orders_computed, converged, orders, plan, timing_ms, cache]
      properties:
        units: {$ref: "#/components/schemas/Units"}
        wavelengths_nm: {type: array, items: {type: number}}
        channels: {type: array, items: {type: string}, description: "The columns of every vector: wavelengths (`radiance`) or `r`, `g`, `b` (`luminance`)."}
        sh_order: {type: array, items: {type: string}, description: "L00, L1-1, L10, L11, L2-2, L2-1, L20, L21, L22."}
        convolved: {type: boolean}
        sh:
          type: array
          minItems: 9
          maxItems: 9
          items: {type: array, items: {type: number}}
          description: "The sky without the sun's disc projected on the real, orthonormal (∫ Y_i Y_j dω = δ_ij) SH of bands l ≤ 2, with Ramamoorthi & Hanrahan's constants on the direction's design-frame components (x east, y up, z south), as three.js's SphericalHarmonics3: Y00 = 0.282095, Y1−1 = 0.488603 y, Y10 = 0.488603 z, Y11 = 0.488603 x, Y2−2 = 1.092548 xy, Y2−1 = 1.092548 yz, Y20 = 0.315392 (3z² − 1), Y21 = 1.092548 xz, Y22 = 0.546274 (x² − y²). `L_i = ∫ L Y_i dω` (radiance × sr: W·m⁻²·nm⁻¹, or linear sRGB with Y in lm·m⁻²); with `convolve` times π, 2π/3, π/4 by band, so that `Σ L_i Y_i(n)` is the irradiance of a surface facing n. Integrated over the sky itself (Gauss–Legendre in cos θ split at the horizon × 256 azimuths), not a baked image."
        sky_horizontal_irradiance: {type: array, items: {type: number}, description: "∫ L cos θ dω over the upper hemisphere, sun's disc excluded: W·m⁻²·nm⁻¹, or lux (linear sRGB with Y in lx)."}
        sh_truncation_bound: {type: array, items: {type: number}, description: "A bound on |sky_horizontal_irradiance − convolved SH at the zenith|: 0.1279 · ‖L_{l≥3}‖₂ (what the bands the answer leaves out can add)."}
        sun:
          type: object
          properties:
            direction: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: "Unit vector toward the sun, design frame."}
            zenith_deg: {type: number}
            azimuth_deg: {type: number}
            above_horizon: {type: boolean}
            direct_irradiance: {type: array, items: {type: number}, description: "On a surface facing the sun after the atmosphere: T(observer → top of atmosphere) · E_sun; 0 below the horizon. W·m⁻²·nm⁻¹ or lux."}
            direct_horizontal_irradiance: {type: array, items: {type: number}, description: "The same times max(cos θ_sun, 0)."}
        orders_computed: {type: integer}
        converged: {type: boolean}
        orders: {$ref: "#/components/schemas/OrderReport"}
        plan: {$ref: "#/components/schemas/Plan"}
        timing_ms:
          type: object
          properties:
            precompute: {type: number}
            integrate: {type: number}
        cache: {type: string, enum: [hit, miss]}
    OrderReport:
      type: object
      properties:
        orders_computed: {type: integer, description: "Orders computed one by one (and GMRES iterations, each one application of an order); the orders after them are the tail (tail_rel)."}
        method:
          type: string
          enum: ["order loop", "order loop, then GMRES", "moments and transfer series"]
          description: >-
            How the orders were summed: order by order on the coarse 4-D grid with a geometric
            tail; the same until the series shows itself too slow for the order cap (ratio of
            orders above 0.9), then the remaining orders solved for at once by GMRES (each of
            its iterations counted in orders_computed, tail_rel the share they add); or (the
            scene plan of a thin sky) order 2 from the angular moments of order 1
            and orders >= 3 as one transfer series in the shape of order 2 (quality draft and
            balanced; high keeps the order loop).
        converged: {type: boolean}
        last_order_rel: {type: number}
        ratio: {type: number}
        tail_rel: {type: number}
        estimated_remaining_rel:
          type: [number, "null"]
          description: "Relative size of the orders not computed; `null` when it cannot be estimated (an order cap reached before the orders began to fall geometrically)."
        order_norms: {type: array, items: {type: number}}
    PlanItem:
      type: object
      required: [what, why]
      properties:
        what: {type: string}
        why: {type: string}
    Plan:
      type: object
      required: [built, skipped]
      properties:
        built: {type: array, items: {$ref: "#/components/schemas/PlanItem"}}
        skipped: {type: array, items: {$ref: "#/components/schemas/PlanItem"}}
    StageTimings:
      type: object
      properties:
        transmittance: {type: number}
        orders: {type: number}
        single: {type: number}
        total: {type: number}
