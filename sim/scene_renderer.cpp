// Draws a scenario with OpenGL 3.3 core: flat-shaded boxes (walls, wall
// sections that have appeared, the kind's floor areas and posts), tori (the
// kind's rings, the next one lit), a floor with a 1 m grid. What a kind adds
// comes from its rules (ScenarioRules::scene). The grid is built once per
// scenario and the torus once per ring size; a frame is a handful of draw
// calls, a glFinish and a colour conversion into the caller's image.
#define GL_GLEXT_PROTOTYPES 1
#include <GL/glcorearb.h>

#include <array>
#include <cmath>
#include <numbers>
#include <string>
#include <thread>
#include <vector>

#include "sim/gl_context.hpp"
#include "sim/render.hpp"
#include "sim/scenario_rules.hpp"

namespace crowddrone::sim {

CameraPose onboard_camera(Vec3 position_m, double yaw_rad) {
  constexpr double ahead_m = 0.2;  // the camera sits at the hull's nose
  return {{position_m.x + ahead_m * std::cos(yaw_rad), position_m.y + ahead_m * std::sin(yaw_rad),
           position_m.z},
          yaw_rad};
}

namespace {

using Mat4 = std::array<float, 16>;  // column-major

Mat4 multiply(const Mat4& a, const Mat4& b) {
  Mat4 r{};
  for (int c = 0; c < 4; ++c)
    for (int row = 0; row < 4; ++row) {
      float s = 0;
      for (int k = 0; k < 4; ++k) s += a[k * 4 + row] * b[c * 4 + k];
      r[c * 4 + row] = s;
    }
  return r;
}

Mat4 translate_scale_rotz(Vec3 t, Vec3 s, double yaw) {
  const auto c = static_cast<float>(std::cos(yaw)), n = static_cast<float>(std::sin(yaw));
  const auto sx = static_cast<float>(s.x), sy = static_cast<float>(s.y),
             sz = static_cast<float>(s.z);
  return {c * sx,
          n * sx,
          0,
          0,
          -n * sy,
          c * sy,
          0,
          0,
          0,
          0,
          sz,
          0,
          static_cast<float>(t.x),
          static_cast<float>(t.y),
          static_cast<float>(t.z),
          1};
}

// World (x forward/left/up) to a GL camera looking along yaw, then perspective.
Mat4 view_projection(const CameraPose& pose, double hfov_deg, double aspect) {
  const double f = 1.0 / std::tan(hfov_deg * std::numbers::pi / 360.0);  // x focal length
  const double near = 0.05, far = 200.0;
  Mat4 proj{};
  proj[0] = static_cast<float>(f);
  proj[5] = static_cast<float>(f * aspect);
  proj[10] = static_cast<float>((far + near) / (near - far));
  proj[11] = -1;
  proj[14] = static_cast<float>(2 * far * near / (near - far));
  // Camera axes: right = (sin yaw, -cos yaw, 0), up = z, back = -(cos yaw, sin yaw, 0).
  const double cy = std::cos(pose.yaw_rad), sy = std::sin(pose.yaw_rad);
  const Vec3 e = pose.eye_m;
  Mat4 view{};
  view[0] = static_cast<float>(sy);
  view[4] = static_cast<float>(-cy);
  view[12] = static_cast<float>(-(sy * e.x - cy * e.y));
  view[9] = 1;
  view[13] = static_cast<float>(-e.z);
  view[2] = static_cast<float>(-cy);
  view[6] = static_cast<float>(-sy);
  view[14] = static_cast<float>(cy * e.x + sy * e.y);
  view[15] = 1;
  return multiply(proj, view);
}

const char* vertex_source = R"(#version 330 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
uniform mat4 view_projection;
uniform mat4 model;
out vec3 world_normal;
void main() {
  world_normal = mat3(model) * normal;
  gl_Position = view_projection * model * vec4(position, 1.0);
}
)";

const char* fragment_source = R"(#version 330 core
in vec3 world_normal;
uniform vec3 colour;
uniform float shading;
out vec4 fragment;
void main() {
  vec3 n = normalize(world_normal);
  float light = 0.62 + 0.38 * max(dot(n, normalize(vec3(0.3, 0.5, 0.8))), 0.0)
              - 0.12 * max(dot(n, vec3(0.0, 0.0, -1.0)), 0.0);
  fragment = vec4(colour * mix(1.0, light, shading), 1.0);
}
)";

struct Mesh {
  GLuint vao = 0;
  GLuint vbo[2] = {0, 0};  // positions, normals
  GLsizei count = 0;
  GLenum mode = GL_TRIANGLES;
};

// From interleaved position + normal; each attribute gets its own buffer, so
// that both start at offset 0 (no integer offsets cast to pointers).
Mesh upload(const std::vector<float>& data, GLenum mode) {
  Mesh m;
  m.mode = mode;
  m.count = static_cast<GLsizei>(data.size() / 6);
  std::vector<float> attribute[2];
  for (auto& a : attribute) a.reserve(data.size() / 2);
  for (std::size_t i = 0; i + 6 <= data.size(); i += 6) {
    attribute[0].insert(attribute[0].end(), data.begin() + static_cast<std::ptrdiff_t>(i),
                        data.begin() + static_cast<std::ptrdiff_t>(i + 3));
    attribute[1].insert(attribute[1].end(), data.begin() + static_cast<std::ptrdiff_t>(i + 3),
                        data.begin() + static_cast<std::ptrdiff_t>(i + 6));
  }
  glGenVertexArrays(1, &m.vao);
  glBindVertexArray(m.vao);
  glGenBuffers(2, m.vbo);
  for (GLuint k = 0; k < 2; ++k) {
    glBindBuffer(GL_ARRAY_BUFFER, m.vbo[k]);
    glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(attribute[k].size() * sizeof(float)),
                 attribute[k].data(), GL_STATIC_DRAW);
    glVertexAttribPointer(k, 3, GL_FLOAT, GL_FALSE, 3 * sizeof(float), nullptr);
    glEnableVertexAttribArray(k);
  }
  return m;
}

void release(Mesh& m) {
  if (m.vbo[0]) glDeleteBuffers(2, m.vbo);
  if (m.vao) glDeleteVertexArrays(1, &m.vao);
  m = {};
}

// A unit cube centred on the origin.
std::vector<float> cube() {
  std::vector<float> v;
  const float faces[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  for (const auto& n : faces) {
    // Two axes spanning the face.
    const float u[3] = {n[1] != 0 || n[2] != 0 ? 1.0f : 0.0f, n[0] != 0 ? 1.0f : 0.0f, 0};
    float w[3] = {n[1] * u[2] - n[2] * u[1], n[2] * u[0] - n[0] * u[2], n[0] * u[1] - n[1] * u[0]};
    const float corners[6][2] = {{-1, -1}, {1, -1}, {1, 1}, {-1, -1}, {1, 1}, {-1, 1}};
    for (const auto& c : corners) {
      for (int k = 0; k < 3; ++k) v.push_back(0.5f * (n[k] + c[0] * u[k] + c[1] * w[k]));
      v.insert(v.end(), {n[0], n[1], n[2]});
    }
  }
  return v;
}

// A torus in the x-z plane (its axis along y), major radius R, tube r.
std::vector<float> torus(double R, double r, int segments = 72, int sides = 12) {
  std::vector<float> v;
  auto vertex = [&](int i, int j) {
    const double a = 2 * std::numbers::pi * i / segments, b = 2 * std::numbers::pi * j / sides;
    const double cx = std::cos(a), cz = std::sin(a);
    const double nx = std::cos(b) * cx, ny = std::sin(b), nz = std::cos(b) * cz;
    v.insert(v.end(), {static_cast<float>(R * cx + r * nx), static_cast<float>(r * ny),
                       static_cast<float>(R * cz + r * nz), static_cast<float>(nx),
                       static_cast<float>(ny), static_cast<float>(nz)});
  };
  for (int i = 0; i < segments; ++i)
    for (int j = 0; j < sides; ++j) {
      vertex(i, j), vertex(i + 1, j), vertex(i + 1, j + 1);
      vertex(i, j), vertex(i + 1, j + 1), vertex(i, j + 1);
    }
  return v;
}

// Grid lines every metre over a rectangle, just above the floor.
std::vector<float> grid(const Rect& r) {
  std::vector<float> v;
  auto line = [&](double x0, double y0, double x1, double y1) {
    v.insert(v.end(), {static_cast<float>(x0), static_cast<float>(y0), 0.003f, 0, 0, 1});
    v.insert(v.end(), {static_cast<float>(x1), static_cast<float>(y1), 0.003f, 0, 0, 1});
  };
  for (double x = std::ceil(r.x0); x <= r.x1; x += 1) line(x, r.y0, x, r.y1);
  for (double y = std::ceil(r.y0); y <= r.y1; y += 1) line(r.x0, y, r.x1, y);
  return v;
}

class SceneRenderer final : public Renderer {
 public:
  explicit SceneRenderer(const CameraSettings& settings)
      : settings_(settings), owner_(std::this_thread::get_id()) {
    if (settings.width < 16 || settings.height < 16 || settings.width > 4096 ||
        settings.height > 4096)
      throw RenderError("camera size must be 16..4096 pixels a side");
    if (settings.hfov_deg < 10 || settings.hfov_deg > 170)
      throw RenderError("camera field of view must be 10..170 degrees");
    context_ = make_gl_context(settings.width, settings.height);
    program_ = link();
    cube_ = upload(cube(), GL_TRIANGLES);
    glViewport(0, 0, settings.width, settings.height);
    glEnable(GL_DEPTH_TEST);  // no culling: the thin tori are seen from both sides
    u_vp_ = glGetUniformLocation(program_, "view_projection");
    u_model_ = glGetUniformLocation(program_, "model");
    u_colour_ = glGetUniformLocation(program_, "colour");
    u_shading_ = glGetUniformLocation(program_, "shading");
  }

  ~SceneRenderer() override {
    release(cube_);
    release(ring_);
    release(grid_);
    if (program_) glDeleteProgram(program_);
  }

  const CameraSettings& settings() const override { return settings_; }

  void render(const Scenario& s, const Progress& progress, const CameraPose& pose,
              Image& out) override {
    if (std::this_thread::get_id() != owner_)
      throw RenderError("a renderer must be used on the thread that created it");
    prepare(s);
    glClearColor(palette::sky.r, palette::sky.g, palette::sky.b, 1);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    glUseProgram(program_);
    const Mat4 vp = view_projection(pose, settings_.hfov_deg,
                                    static_cast<double>(settings_.width) / settings_.height);
    glUniformMatrix4fv(u_vp_, 1, GL_FALSE, vp.data());

    // Floor and grid.
    const Rect& r = s.interior;
    draw_box(
        {{(r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2, -0.01}, {r.x1 - r.x0 + 2, r.y1 - r.y0 + 2, 0.02}},
        palette::floor, 1.0f);
    draw(grid_, translate_scale_rotz({0, 0, 0}, {1, 1, 1}, 0), palette::grid, 0.0f);

    const std::vector<Box> walls = s.boundary_walls();
    for (std::size_t i = 0; i < walls.size(); ++i) draw_box(walls[i], palette::walls[i], 1.0f);
    for (const Box& b : progress.walls) draw_box(b, palette::dbp_wall, 1.0f);

    // What the scenario's kind adds: floor areas, posts, then the rings.
    items_.areas.clear();
    items_.posts.clear();
    items_.hoops.clear();
    s.rules().scene(s, progress, items_);
    for (const SceneItems::Area& area : items_.areas) {
      if (!area.on_camera) continue;
      const Rect& g = area.rect;
      draw_box({{(g.x0 + g.x1) / 2, (g.y0 + g.y1) / 2, 0.01}, {g.x1 - g.x0, g.y1 - g.y0, 0.02}},
               area.colour, 0.5f);
    }
    for (const SceneItems::Post& post : items_.posts) draw_box(post.box, post.colour, 1.0f);
    for (const SceneItems::Hoop& hoop : items_.hoops) {
      draw(torus_mesh(hoop.radius_m, hoop.tube_m),
           translate_scale_rotz(hoop.centre, {1, 1, 1}, hoop.yaw_rad),
           hoop.lit ? palette::next_ring : palette::ring, hoop.lit ? 0.25f : 1.0f);
    }
    glFinish();

    // RGBA top-first -> BGR, into a buffer sized once.
    const std::size_t n = static_cast<std::size_t>(settings_.width) * settings_.height;
    out.width = settings_.width;
    out.height = settings_.height;
    out.bgr.resize(n * 3);
    const std::uint8_t* px = context_->pixels();
    for (std::size_t i = 0; i < n; ++i) {
      out.bgr[3 * i] = px[4 * i + 2];
      out.bgr[3 * i + 1] = px[4 * i + 1];
      out.bgr[3 * i + 2] = px[4 * i];
    }
  }

 private:
  // Builds the scenario's floor grid the first time it is drawn.
  void prepare(const Scenario& s) {
    if (prepared_for_ == &s && prepared_name_ == s.name) return;
    release(grid_);
    grid_ = upload(grid(s.interior), GL_LINES);
    prepared_for_ = &s;
    prepared_name_ = s.name;
  }

  // The torus of a ring size, built when a size is first drawn.
  const Mesh& torus_mesh(double radius_m, double tube_m) {
    if (ring_.vao == 0 || ring_radius_m_ != radius_m || ring_tube_m_ != tube_m) {
      release(ring_);
      ring_ = upload(torus(radius_m, tube_m), GL_TRIANGLES);
      ring_radius_m_ = radius_m;
      ring_tube_m_ = tube_m;
    }
    return ring_;
  }

  void draw(const Mesh& m, const Mat4& model, palette::Rgb c, float shading) {
    glUniformMatrix4fv(u_model_, 1, GL_FALSE, model.data());
    glUniform3f(u_colour_, c.r, c.g, c.b);
    glUniform1f(u_shading_, shading);
    glBindVertexArray(m.vao);
    glDrawArrays(m.mode, 0, m.count);
  }
  void draw_box(const Box& b, palette::Rgb c, float shading) {
    draw(cube_, translate_scale_rotz(b.centre, b.size, 0), c, shading);
  }

  static GLuint compile(GLenum type, const char* source) {
    const GLuint sh = glCreateShader(type);
    glShaderSource(sh, 1, &source, nullptr);
    glCompileShader(sh);
    GLint ok = 0;
    glGetShaderiv(sh, GL_COMPILE_STATUS, &ok);
    if (!ok) {
      char log[1024];
      glGetShaderInfoLog(sh, sizeof log, nullptr, log);
      throw RenderError(std::string("shader: ") + log);
    }
    return sh;
  }
  static GLuint link() {
    const GLuint vs = compile(GL_VERTEX_SHADER, vertex_source);
    const GLuint fs = compile(GL_FRAGMENT_SHADER, fragment_source);
    const GLuint p = glCreateProgram();
    glAttachShader(p, vs);
    glAttachShader(p, fs);
    glLinkProgram(p);
    glDeleteShader(vs);
    glDeleteShader(fs);
    GLint ok = 0;
    glGetProgramiv(p, GL_LINK_STATUS, &ok);
    if (!ok) throw RenderError("shader program did not link");
    return p;
  }

  CameraSettings settings_;
  std::thread::id owner_;
  std::unique_ptr<GlContext> context_;  // destroyed after the destructor has freed the GL objects
  GLuint program_ = 0;
  Mesh cube_, ring_, grid_;
  GLint u_vp_ = -1, u_model_ = -1, u_colour_ = -1, u_shading_ = -1;
  double ring_radius_m_ = 0, ring_tube_m_ = 0;  // the size ring_ was built for
  const Scenario* prepared_for_ = nullptr;
  std::string prepared_name_;
  SceneItems items_;  // reused every frame
};

}  // namespace

std::unique_ptr<Renderer> make_renderer(const CameraSettings& settings) {
  return std::make_unique<SceneRenderer>(settings);
}

}  // namespace crowddrone::sim
