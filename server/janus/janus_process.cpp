#include "server/janus/janus_process.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>
#include <vector>

extern char** environ;

namespace crowddrone::server::janus {

namespace fs = std::filesystem;

namespace {

// Debian's janus: its plugins and transports. Only the two used are linked
// into the generated folder, so that Janus loads nothing else.
const fs::path debian_plugins = "/usr/lib/x86_64-linux-gnu/janus/plugins";
const fs::path debian_transports = "/usr/lib/x86_64-linux-gnu/janus/transports";

std::string random_key() {
  std::random_device seed;
  std::ostringstream out;
  for (int i = 0; i < 4; ++i) out << std::hex << seed();
  return out.str();
}

// A libconfig string: quotes and backslashes escaped (the values are ours,
// but a path may hold anything).
std::string quoted(const std::string& v) {
  std::string out = "\"";
  for (char c : v) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

bool port_open(const std::string& ip, int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  ::inet_pton(AF_INET, ip == "0.0.0.0" ? "127.0.0.1" : ip.c_str(), &a.sin_addr);
  const bool ok = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  ::close(fd);
  return ok;
}

}  // namespace

std::vector<JanusFile> janus_config(const JanusSettings& s) {
  const std::string dir = s.dir.string();
  std::ostringstream core;
  core << "general: {\n"
       << "  configs_folder = " << quoted(dir) << "\n"
       << "  plugins_folder = " << quoted(dir + "/plugins") << "\n"
       << "  transports_folder = " << quoted(dir + "/transports") << "\n"
       << "  events_folder = " << quoted(dir + "/none") << "\n"
       << "  loggers_folder = " << quoted(dir + "/none") << "\n"
       << "  debug_level = 4\n"
       << "  debug_timestamps = true\n"
       << "  debug_colors = false\n"
       << "  admin_secret = " << quoted(s.admin_key) << "\n";
  if (s.event_loops > 0) core << "  event_loops = " << s.event_loops << "\n";
  core << "}\n"
       << "certificates: {\n}\n"
       << "media: {\n  rtp_port_range = " << quoted(s.rtp_port_range) << "\n}\n"
       << "nat: {\n  nice_debug = false\n  ignore_mdns = true\n";
  if (!s.ice_enforce.empty()) core << "  ice_enforce_list = " << quoted(s.ice_enforce) << "\n";
  core << "}\n"
       << "plugins: {\n}\ntransports: {\n}\nloggers: {\n}\nevents: {\n  broadcast = false\n}\n";
  std::ostringstream streaming;
  streaming << "general: {\n  admin_key = " << quoted(s.admin_key) << "\n}\n"
            << "crowddrone: {\n"
            << "  type = \"rtp\"\n"
            << "  id = " << s.mountpoint << "\n"
            << "  description = \"CrowdDrone camera\"\n"
            << "  secret = " << quoted(s.admin_key) << "\n"
            << "  datatype = \"text\"\n"
            << "  media = (\n"
            << "    { type = \"video\", mid = \"v\", label = \"camera\", port = " << s.video_port
            << ", rtcpport = " << s.video_port + 1
            << ", pt = 100, codec = \"vp8\", iface = " << quoted(s.media_iface) << " },\n"
            << "    { type = \"data\", mid = \"d\", label = \"frames\", port = " << s.data_port
            << ", iface = " << quoted(s.media_iface) << ", datatype = \"text\" }\n"
            << "  )\n"
            << "}\n";
  std::ostringstream ws;
  ws << "general: {\n  json = \"compact\"\n  ws = true\n  ws_port = " << s.ws_port
     << "\n  ws_ip = " << quoted(s.ws_ip) << "\n  wss = false\n}\n"
     << "admin: {\n  admin_ws = false\n  admin_wss = false\n}\n";
  return {{"janus.jcfg", core.str()},
          {"janus.plugin.streaming.jcfg", streaming.str()},
          {"janus.transport.websockets.jcfg", ws.str()}};
}

JanusProcess::JanusProcess(JanusSettings settings, std::chrono::milliseconds ready_within)
    : settings_(std::move(settings)) {
  JanusSettings& s = settings_;
  if (s.dir.empty()) throw JanusError("janus: no folder for its configuration");
  if (s.admin_key.empty()) s.admin_key = random_key();
  std::error_code ec;
  fs::create_directories(s.dir / "plugins", ec);
  fs::create_directories(s.dir / "transports", ec);
  fs::create_directories(s.dir / "none", ec);
  if (ec) throw JanusError("janus: cannot make " + s.dir.string() + ": " + ec.message());
  const auto link = [&](const fs::path& from, const fs::path& to) {
    if (!fs::exists(from))
      throw JanusError("janus: " + from.string() + " is missing (scripts/setup installs janus)");
    fs::remove(to, ec);
    fs::create_symlink(from, to, ec);
    if (ec) throw JanusError("janus: cannot link " + to.string() + ": " + ec.message());
  };
  link(debian_plugins / "libjanus_streaming.so", s.dir / "plugins" / "libjanus_streaming.so");
  link(debian_transports / "libjanus_websockets.so",
       s.dir / "transports" / "libjanus_websockets.so");
  for (const JanusFile& f : janus_config(s)) {
    std::ofstream out(s.dir / f.name, std::ios::trunc);
    out << f.text;
    if (!out) throw JanusError("janus: cannot write " + (s.dir / f.name).string());
  }
  if (port_open(s.ws_ip, s.ws_port))
    throw JanusError("janus: port " + std::to_string(s.ws_port) + " on " + s.ws_ip +
                     " is taken (another Janus?)");
  posix_spawn_file_actions_t files;
  posix_spawn_file_actions_init(&files);
  const std::string log = log_file().string();
  posix_spawn_file_actions_addopen(&files, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&files, 1, 2);
  posix_spawn_file_actions_addopen(&files, 0, "/dev/null", O_RDONLY, 0);
  const std::string folder = s.dir.string(), core = (s.dir / "janus.jcfg").string();
  std::vector<std::string> args = {s.binary, "-F", folder, "-C", core, "-o"};
  std::vector<char*> argv;
  argv.reserve(args.size() + 1);
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const int spawned = posix_spawnp(&pid_, s.binary.c_str(), &files, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&files);
  if (spawned != 0) {
    pid_ = -1;
    throw JanusError("janus: cannot start " + s.binary + ": " + std::strerror(spawned) +
                     " (scripts/setup installs Debian's janus)");
  }
  const auto end = std::chrono::steady_clock::now() + ready_within;
  while (!port_open(s.ws_ip, s.ws_port)) {
    if (!running()) {
      const std::string tail = log_tail();
      stop();
      throw JanusError("janus: it stopped at start:\n" + tail);
    }
    if (std::chrono::steady_clock::now() > end) {
      const std::string tail = log_tail();
      stop();
      throw JanusError("janus: its WebSocket port " + std::to_string(s.ws_port) +
                       " did not open within " + std::to_string(ready_within.count()) + " ms:\n" +
                       tail);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

JanusProcess::~JanusProcess() { stop(); }

bool JanusProcess::running() const {
  if (pid_ <= 0 || reaped_) return false;
  int status = 0;
  const pid_t r = ::waitpid(pid_, &status, WNOHANG);
  if (r == pid_) {
    reaped_ = true;
    status_ = status;
  }
  return r == 0;
}

int JanusProcess::stop() {
  if (pid_ <= 0) return -1;
  if (!reaped_) {
    ::kill(pid_, SIGTERM);
    int status = 0;
    const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    pid_t done = 0;
    while ((done = ::waitpid(pid_, &status, WNOHANG)) == 0 &&
           std::chrono::steady_clock::now() < end)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (done == 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, &status, 0);
    }
    status_ = status;
  }
  pid_ = -1;
  reaped_ = false;
  return WIFEXITED(status_) ? WEXITSTATUS(status_) : 128 + WTERMSIG(status_);
}

std::string JanusProcess::log_tail(std::size_t bytes) const {
  std::ifstream in(log_file(), std::ios::binary);
  std::ostringstream all;
  all << in.rdbuf();
  const std::string text = all.str();
  return text.size() <= bytes ? text : text.substr(text.size() - bytes);
}

}  // namespace crowddrone::server::janus
