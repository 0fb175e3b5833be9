-- POST /v1/radiance, earth preset at the default (balanced) quality, 16 views.
local views = {}
for i = 0, 15 do
  views[#views + 1] = string.format('{"zenith_deg": %.1f, "azimuth_deg": %.1f}', 5 + 5.5 * i, 22.5 * i)
end
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
wrk.body = '{"atmosphere": {"preset": "earth"}, "sun": {"zenith_deg": 60, "azimuth_deg": 90}, "views": [' .. table.concat(views, ", ") .. '], "units": "luminance"}'
