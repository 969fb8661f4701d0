// `crowddrone relay`: WebRTC video past one machine. A drone's server encodes
// its camera once and sends the RTP to its own Janus and to each address of
// janus.relays; on each of those machines this command runs a Janus of its
// own, with the same generated configuration (server/janus/), whose
// mountpoint receives on that machine's address and whose WebSocket API
// listens there, so that a share of the audience watches through it (nginx's
// upstream for /janus-ws/ lists every Janus: docs/VIDEO.md). The ports and
// the mountpoint come from the same janus.* keys as the server's. Runs until
// SIGINT or SIGTERM, or until Janus ends.
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/address_v4.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <chrono>
#include <csignal>
#include <functional>
#include <iostream>

#include "server/base/log.hpp"
#include "server/cli/cli.hpp"
#include "server/cli/configure.hpp"
#include "server/janus/janus_process.hpp"

namespace crowddrone::server {

namespace {

namespace net = boost::asio;

constexpr OptionSpec relay_options[] = {
    {"listen", "ADDRESS",
     "this machine's IPv4 address: the mountpoint receives the drone's RTP there "
     "(janus.video_port, janus.data_port) and the WebSocket API listens there (janus.ws_port)"},
    {"dir", "DIR", "Janus's generated configuration and log (default crowddrone-relay/)"},
    {"config", "FILE", "a configuration file over config/crowddrone.json (its janus.* keys)"},
    {"set", "KEY=VALUE", "set a configuration key, e.g. --set janus.ws_port=8188"},
    {"log-level", "LEVEL", "server.log_level"},
    {"config-dir", "DIR", "where crowddrone.json is"},
    {"help", "", "this text"},
};

}  // namespace

int relay_command(std::span<const std::string> args) {
  const Options opts(args, relay_options);
  if (opts.has("help")) {
    std::cout << "Usage: crowddrone relay --listen ADDRESS [--set janus.KEY=V ...]\n"
                 "Runs a Janus that relays a drone's WebRTC camera: the drone's server (with "
                 "janus.relays\nnaming ADDRESS) sends it the stream, and a share of the "
                 "audience watches through it.\nSIGINT or SIGTERM stops it.\n\n"
              << describe(relay_options);
    return 0;
  }
  Config config;
  std::string listen;
  try {
    config = configure(opts, config_dir(opts));
    listen = opts.required("listen");
    boost::system::error_code ec;
    const auto address = net::ip::make_address_v4(listen, ec);
    if (ec || address.is_loopback() || address.is_unspecified())
      throw UsageError("--listen: expected this machine's own IPv4 address (not loopback), got '" +
                       listen + "'");
  } catch (const UsageError& e) {
    std::cerr << "crowddrone relay: " << e.what() << " (see --help)\n";
    return 2;
  } catch (const std::exception& e) {  // ConfigError, std::invalid_argument
    std::cerr << "crowddrone relay: " << e.what() << "\n";
    return 2;
  }
  set_log_level(config.server.log_level);
  const Config::Janus& j = config.janus;
  janus::JanusSettings js;
  js.binary = j.binary;
  js.dir = opts.get("dir").value_or("crowddrone-relay");
  js.ws_ip = listen;
  js.ws_port = j.ws_port;
  js.video_port = j.video_port;
  js.data_port = j.data_port;
  js.mountpoint = j.mountpoint;
  js.media_iface = listen;
  js.ice_enforce = j.ice_enforce;
  js.rtp_port_range = j.rtp_ports;
  js.event_loops = j.event_loops;
  std::signal(SIGPIPE, SIG_IGN);
  try {
    janus::JanusProcess janus(js);
    std::cout << "Relaying mountpoint " << j.mountpoint << ": RTP on " << listen << ":"
              << j.video_port << ", WebSocket ws://" << listen << ":" << j.ws_port
              << "/ (Janus pid " << janus.pid() << ", its log " << janus.log_file().string()
              << "; Ctrl-C stops)\n"
              << std::flush;
    net::io_context ioc;
    net::signal_set signals(ioc, SIGINT, SIGTERM);
    bool ended = false;
    signals.async_wait([&](const boost::system::error_code& ec, int sig) {
      if (!ec) log().info("relay: signal {}: stopping", sig);
      ioc.stop();
    });
    net::steady_timer watch(ioc);
    std::function<void()> check = [&] {
      watch.expires_after(std::chrono::seconds(1));
      watch.async_wait([&](const boost::system::error_code& ec) {
        if (ec) return;
        if (!janus.running()) {
          ended = true;
          ioc.stop();
          return;
        }
        check();
      });
    };
    check();
    ioc.run();
    if (ended) {
      std::cerr << "crowddrone relay: Janus ended; the end of its log:\n" << janus.log_tail();
      return 1;
    }
    janus.stop();
  } catch (const janus::JanusError& e) {
    std::cerr << "crowddrone relay: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace crowddrone::server
