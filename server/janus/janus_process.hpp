// Janus as a real component: its configuration generated into a folder of
// its own (the core, the streaming plugin with one mountpoint for the
// camera, the WebSocket transport; every other plugin and transport left
// out), the process started with it and stopped with the server.
//
// Janus gathers no ICE candidate on the loopback interface (its ice.c skips
// IFF_LOOPBACK before the enforce list is read): a browser on the same host
// reaches it on one of the host's other addresses (`ice_enforce`, e.g. the
// interface of a network namespace's dummy link in the tests).
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

namespace crowddrone::server::janus {

struct JanusError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct JanusSettings {
  std::string binary = "janus";
  std::filesystem::path dir;        ///< the generated configuration and Janus's log
  std::string ws_ip = "127.0.0.1";  ///< where its WebSocket API listens (the pages', via nginx)
  int ws_port = 8188;
  int video_port = 5004;  ///< the mountpoint's RTP video port (and RTCP on the next one)
  int data_port = 5006;   ///< its data port: one text message per datagram, to each viewer
  int mountpoint = 1;
  std::string media_iface =
      "127.0.0.1";          ///< where the mountpoint receives the RTP (a relay: its address)
  std::string admin_key;    ///< the streaming plugin's key to create mountpoints ("": random)
  std::string ice_enforce;  ///< interfaces or address prefixes ICE may use ("": all but loopback)
  std::string rtp_port_range = "20000-40000";  ///< ICE's ports
  int event_loops = 0;  ///< media threads shared by the handles (0: a thread per handle)
};

/// The files of the folder (name and text), as they are written.
struct JanusFile {
  std::string name, text;
};
std::vector<JanusFile> janus_config(const JanusSettings& s);

class JanusProcess {
 public:
  /// Writes the configuration, starts Janus and waits (at most `ready_within`)
  /// until its WebSocket port accepts connections. Throws JanusError naming
  /// what failed, with the end of Janus's log.
  explicit JanusProcess(JanusSettings settings,
                        std::chrono::milliseconds ready_within = std::chrono::seconds(10));
  ~JanusProcess();  ///< stop()
  JanusProcess(const JanusProcess&) = delete;
  JanusProcess& operator=(const JanusProcess&) = delete;

  /// SIGTERM, then SIGKILL after 5 s; idempotent. Returns its exit status
  /// (128 + signal when killed), -1 when it was stopped already.
  int stop();
  bool running() const;
  pid_t pid() const { return pid_; }
  const JanusSettings& settings() const { return settings_; }
  std::filesystem::path log_file() const { return settings_.dir / "janus.log"; }
  /// The last `bytes` of Janus's log.
  std::string log_tail(std::size_t bytes = 2000) const;

 private:
  JanusSettings settings_;
  pid_t pid_ = -1;
  mutable bool reaped_ = false;  // running() saw it end: status_ holds how
  mutable int status_ = 0;
};

}  // namespace crowddrone::server::janus
