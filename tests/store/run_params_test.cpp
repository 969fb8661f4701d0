// runs.params: encode and decode in one place, bit for bit, and old logs and
// bad text decode to defaults rather than crash.
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>

#include "server/store/run_params.hpp"
#include "server/store/store.hpp"

using namespace crowddrone;
using namespace crowddrone::server;

namespace {
void check_same(const RunParams& a, const RunParams& b) {
  // Bit for bit: == on doubles, no tolerance.
  CHECK(a.params.window_s == b.params.window_s);
  CHECK(a.params.alpha == b.params.alpha);
  CHECK(a.params.w0 == b.params.w0);
  CHECK(a.arena.hold_s == b.arena.hold_s);
  CHECK(a.arena.max_speed_mps == b.arena.max_speed_mps);
  CHECK(a.arena.max_yaw_rate_rps == b.arena.max_yaw_rate_rps);
  CHECK(a.arena.dt_s == b.arena.dt_s);
  CHECK(a.arena.sample_hz == b.arena.sample_hz);
  CHECK(a.crowd == b.crowd);
  CHECK(a.extra == b.extra);
}
}  // namespace

TEST_CASE("run parameters round-trip bit for bit, extra keys included", "[store][params]") {
  RunParams p;
  p.params = {0.1 + 0.2, 1.0 / 3.0, std::nextafter(0.5, 1.0)};
  p.arena.hold_s = 1e-300;
  p.arena.max_speed_mps = 2.0 / 3.0;
  p.arena.max_yaw_rate_rps = std::numeric_limits<double>::denorm_min();
  p.arena.dt_s = 0.0001;
  p.arena.sample_hz = 123.456789012345678;
  p.crowd = "optimal:5,\"malicious\":1\\";  // quotes and backslashes survive
  p.extra = {{"repeat", 3}, {"malicious", 0.1}, {"note", "é"}};
  const std::string json = encode(p);
  check_same(decode(json), p);
  CHECK(json.rfind("{\"window_s\":", 0) == 0);  // the named keys first, in their order
  CHECK(json.find("\"crowd\"") < json.find("\"malicious\":0.1"));

  RunParams defaults;
  check_same(decode(encode(defaults)), defaults);
}

TEST_CASE("stored parameters of existing runs decode", "[store][params]") {
  // As run_params_json wrote them before this module (snprintf, %.17g).
  const RunParams p = decode(
      "{\"window_s\":2,\"alpha\":0.93999999999999995,\"w0\":0.5,\"hold_s\":1,"
      "\"max_speed_mps\":1.5,\"max_yaw_rate_rps\":0.80000000000000004,\"dt_s\":0.001,"
      "\"sample_hz\":50,\"crowd\":\"optimal:5,malicious:1\",\"repeat\":3,\"malicious\":0.100000}");
  CHECK(p.params.window_s == 2.0);
  CHECK(p.params.alpha == 0.94);
  CHECK(p.arena.max_speed_mps == 1.5);
  CHECK(p.arena.max_yaw_rate_rps == 0.8);
  CHECK(p.arena.dt_s == 0.001);
  CHECK(p.crowd == "optimal:5,malicious:1");
  CHECK(p.extra == nlohmann::json{{"repeat", 3}, {"malicious", 0.1}});
}

TEST_CASE("bad parameter text decodes to defaults, key by key, never a crash", "[store][params]") {
  const RunParams d;
  for (const char* text : {"", "not json", "[1, 2]", "null", "42", "{\"alpha\":", "\"str\""})
    check_same(decode(text), d);
  const RunParams p =
      decode(R"({"window_s":"3","alpha":null,"w0":[1],"hold_s":2.5,"crowd":7,"dt_s":true})");
  CHECK(p.params.window_s == d.params.window_s);
  CHECK(p.params.alpha == d.params.alpha);
  CHECK(p.params.w0 == d.params.w0);
  CHECK(p.arena.hold_s == 2.5);  // the good key still counts
  CHECK(p.crowd.empty());
  CHECK(p.arena.dt_s == d.arena.dt_s);
  CHECK(p.extra.empty());  // the named keys never land in extra

  // JSON has no NaN: written as null, read back as the default.
  RunParams nan;
  nan.params.alpha = std::numeric_limits<double>::quiet_NaN();
  CHECK(decode(encode(nan)).params.alpha == d.params.alpha);
  // An extra key that repeats a named one does not override it.
  RunParams clash;
  clash.extra = {{"alpha", 0.1}};
  CHECK(decode(encode(clash)).params.alpha == d.params.alpha);
}
