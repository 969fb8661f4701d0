// What the camera and the map show, checked by pixel probes.
#include <catch2/catch.hpp>
#include <thread>

#include "sim/jpeg.hpp"
#include "sim/kinds/dynamic_blocked_path.hpp"
#include "sim/render.hpp"
#include "sim/top_down.hpp"

using namespace crowddrone::sim;

namespace {

const std::filesystem::path config = CROWDDRONE_CONFIG_DIR;

struct Px {
  int b, g, r;
};
Px at(const Image& im, int x, int y) {
  const std::size_t i = (static_cast<std::size_t>(y) * im.width + x) * 3;
  return {im.bgr[i], im.bgr[i + 1], im.bgr[i + 2]};
}

// Pixels in the central box (a fraction of each side) satisfying `pred`.
template <class F>
int count_centre(const Image& im, double fraction, F pred) {
  const int w = static_cast<int>(im.width * fraction), h = static_cast<int>(im.height * fraction);
  int n = 0;
  for (int y = (im.height - h) / 2; y < (im.height + h) / 2; ++y)
    for (int x = (im.width - w) / 2; x < (im.width + w) / 2; ++x) n += pred(at(im, x, y)) ? 1 : 0;
  return n;
}

bool lit_green(Px p) { return p.g > 170 && p.r < 110 && p.b < 110; }
bool orange(Px p) { return p.r > 170 && p.g > 60 && p.g < 170 && p.b < 60; }
bool magenta(Px p) { return p.r > 80 && p.b > 80 && 2 * p.g < std::min(p.r, p.b); }

Renderer& renderer() {
  static std::unique_ptr<Renderer> r = make_renderer();  // this test thread owns it
  return *r;
}

}  // namespace

TEST_CASE("the onboard frame has the configured size", "[render]") {
  const Scenario s = find_scenario("figure-of-eight", config);
  Image im;
  renderer().render(s, Progress{}, onboard_camera({0, -2, 1.3}, 1.57), im);
  CHECK(im.width == 640);
  CHECK(im.height == 480);
  CHECK(im.bgr.size() == 640u * 480u * 3u);
  // Sky at the top, floor at the bottom.
  const Px top = at(im, 320, 5), bottom = at(im, 320, 475);
  CHECK(top.b > 200);
  CHECK(std::abs(bottom.r - bottom.g) < 25);
  CHECK(bottom.r < 180);
}

TEST_CASE("facing the next ring from 2 m, its lit colour appears near the centre", "[render]") {
  const Scenario s = find_scenario("figure-of-eight", config);
  Progress p;
  p.next_ring = 1;  // ring 2
  const Ring& ring = s.rings[static_cast<std::size_t>(s.path[1])];
  const Vec2 n = ring.normal();
  const CameraPose pose{{ring.centre.x - 2 * n.x, ring.centre.y - 2 * n.y, 1.3},
                        std::atan2(n.y, n.x)};
  Image im;
  renderer().render(s, p, pose, im);
  const int green = count_centre(im, 0.6, lit_green);
  INFO("lit pixels near the centre: " << green);
  CHECK(green > 100);
  // The same ring when it is not next is drawn orange, and nothing there is lit.
  p.next_ring = 3;
  renderer().render(s, p, pose, im);
  CHECK(count_centre(im, 0.6, lit_green) == 0);
  CHECK(count_centre(im, 0.6, orange) > 100);
}

TEST_CASE("facing a wall, its colour fills the centre, each wall its own", "[render]") {
  const Scenario s = find_scenario("figure-of-eight", config);
  struct Case {
    Vec3 eye;
    double yaw;
    palette::Rgb colour;
  };
  const Case cases[] = {{{-7, 0.3, 1.3}, 3.14159, palette::walls[0]},
                        {{7, 0.3, 1.3}, 0.0, palette::walls[1]},
                        {{-4.0, -3.5, 1.3}, -1.5708, palette::walls[2]},
                        {{4.0, 3.5, 1.3}, 1.5708, palette::walls[3]}};
  std::vector<Px> centres;
  for (const Case& c : cases) {
    Image im;
    renderer().render(s, Progress{}, {c.eye, c.yaw}, im);
    // The shaded colour keeps the hue: compare channel ratios with the palette's.
    const int hits = count_centre(im, 0.3, [&](Px p) {
      const double scale = (p.r + p.g + p.b) / (255.0 * (c.colour.r + c.colour.g + c.colour.b));
      return std::abs(p.r - 255 * c.colour.r * scale) < 20 &&
             std::abs(p.g - 255 * c.colour.g * scale) < 20 &&
             std::abs(p.b - 255 * c.colour.b * scale) < 20 && scale > 0.5;
    });
    const int total = static_cast<int>(640 * 0.3) * static_cast<int>(480 * 0.3);
    INFO("wall colour " << c.colour.r << "," << c.colour.g << "," << c.colour.b << ": " << hits
                        << " of " << total);
    CHECK(hits > total * 8 / 10);
    centres.push_back(at(im, 320, 240));
  }
  for (std::size_t i = 0; i < centres.size(); ++i)
    for (std::size_t j = i + 1; j < centres.size(); ++j)
      CHECK(std::abs(centres[i].r - centres[j].r) + std::abs(centres[i].g - centres[j].g) +
                std::abs(centres[i].b - centres[j].b) >
            60);
}

TEST_CASE("after a DBP wall spawns its colour appears ahead", "[render]") {
  const Scenario s = find_scenario("dynamic-blocked-path", config);
  const CameraPose pose = onboard_camera({6.0, 0.0, 1.3}, 0.0);
  Progress p;
  Image before, after;
  renderer().render(s, p, pose, before);
  CHECK(count_centre(before, 0.3, magenta) == 0);
  for (const Box& b : wall_sections(s, s.triggers[0], 0.0, 0)) p.walls.push_back(b);
  renderer().render(s, p, pose, after);
  CHECK(count_centre(after, 0.3, magenta) > 0.9 * 192 * 144);
  // The goal is visible far down the corridor before the wall hides it.
  CHECK(count_centre(before, 0.3, [](Px q) { return q.r > 200 && q.g > 170 && q.b < 80; }) > 0);
}

TEST_CASE("resolution and field of view are configurable", "[render]") {
  const Scenario s = find_scenario("figure-of-eight", config);
  std::thread([&] {
    auto wide = make_renderer({1280, 720, 90});
    auto narrow = make_renderer({320, 240, 40});
    Image a, b;
    const CameraPose pose{{7, 0.3, 1.3}, 0.0};
    wide->render(s, Progress{}, pose, a);
    narrow->render(s, Progress{}, pose, b);
    CHECK(a.width == 1280);
    CHECK(a.height == 720);
    CHECK(b.width == 320);
    // A narrow field of view sees only the wall ahead: its corners too.
    CHECK(at(b, 2, 2).b > at(b, 2, 2).r + 60);
    CHECK_THROWS_AS(make_renderer({8, 8, 90}), RenderError);
    CHECK_THROWS_AS(make_renderer({640, 480, 200}), RenderError);
  }).join();
}

TEST_CASE("a renderer refuses to draw on another thread", "[render]") {
  const Scenario s = find_scenario("figure-of-eight", config);
  Image im;
  bool threw = false;
  Renderer& mine = renderer();  // made on this thread
  std::thread([&] {
    try {
      mine.render(s, Progress{}, {{0, 0, 1.3}, 0}, im);
    } catch (const RenderError&) {
      threw = true;
    }
  }).join();
  CHECK(threw);
}

TEST_CASE("JPEG: right size, decodes, quality changes the size", "[render]") {
  const Scenario s = find_scenario("figure-of-eight", config);
  Image im;
  renderer().render(s, Progress{}, onboard_camera({0, -2, 1.3}, 1.57), im);
  JpegEncoder q80(80), q30(30);
  const std::vector<std::uint8_t> a = q80.encode(im);
  const std::vector<std::uint8_t> b = q30.encode(im);
  REQUIRE(a.size() > 1000);
  CHECK(a[0] == 0xFF);
  CHECK(a[1] == 0xD8);  // SOI
  CHECK(a[a.size() - 2] == 0xFF);
  CHECK(a.back() == 0xD9);  // EOI
  CHECK(b.size() < a.size());
  const Image back = decode_image(a);
  CHECK(back.width == 640);
  CHECK(back.height == 480);
  CHECK(std::abs(at(back, 320, 5).b - at(im, 320, 5).b) < 12);
  // The encoder's buffer is reused: a second frame keeps its storage.
  const std::uint8_t* data = q80.encode(im).data();
  CHECK(q80.encode(im).data() == data);
  CHECK_THROWS(JpegEncoder(0));
  CHECK(decode_image({1, 2, 3}).width == 0);
}

TEST_CASE("the top-down map puts the drone marker, rings and walls where they are", "[render]") {
  const Scenario s = find_scenario("figure-of-eight", config);
  const TopDownMap map(s, 40);
  CHECK(map.width() == 20 * 40);
  CHECK(map.height() == 12 * 40);
  const MapPixel origin = map.pixel_of({0, 0});
  CHECK(origin.x == 400);
  CHECK(origin.y == 240);
  Progress p;
  p.next_ring = 1;  // ring 2 is lit
  Image im;
  const Vec2 drone{3.0, -1.5};
  map.draw(p, {{0, 0}, {1, -1}, {3, -1.5}}, TopDownMap::DronePose{drone, 0.4}, im);
  const MapPixel d = map.pixel_of(drone);
  const Px c = at(im, d.x, d.y);
  // The marker points along the heading (yaw 0.4): its tip is ahead, nothing behind.
  auto is_marker = [&](Vec2 w) {
    const MapPixel q = map.pixel_of(w);
    const Px x = at(im, q.x, q.y);
    return x.b == TopDownMap::marker_bgr[0] && x.r == TopDownMap::marker_bgr[2];
  };
  const Vec2 f{std::cos(0.4), std::sin(0.4)};
  CHECK(is_marker(drone + 0.3 * f));
  CHECK_FALSE(is_marker(drone - 0.4 * f));
  CHECK(c.b == TopDownMap::marker_bgr[0]);
  CHECK(c.g == TopDownMap::marker_bgr[1]);
  CHECK(c.r == TopDownMap::marker_bgr[2]);
  const Ring& ring2 = s.rings[static_cast<std::size_t>(s.path[1])];
  const MapPixel r2 = map.pixel_of(ring2.centre.xy());
  CHECK(lit_green(at(im, r2.x, r2.y)));
  const MapPixel r5 = map.pixel_of(s.rings[4].centre.xy());
  CHECK(orange(at(im, r5.x, r5.y)));
  // The +x wall's colour on the map's right edge of the room.
  const MapPixel wall = map.pixel_of({9.0, 0.0});
  CHECK(at(im, wall.x, wall.y).b > 150);
  // DBP walls are drawn once they appear.
  const Scenario dbp = find_scenario("dynamic-blocked-path", config);
  const TopDownMap dmap(dbp, 20);
  Progress q;
  for (const Box& b : wall_sections(dbp, dbp.triggers[0], 0.0, 1)) q.walls.push_back(b);
  dmap.draw(q, {}, std::nullopt, im);
  const MapPixel w = dmap.pixel_of({9.0, 0.0});
  CHECK(magenta(at(im, w.x, w.y)));
  const MapPixel g = dmap.pixel_of({40.0, 1.0});
  CHECK(at(im, g.x, g.y).r > 200);
}
