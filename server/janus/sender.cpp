#include "server/janus/sender.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <stdexcept>

namespace crowddrone::server::janus {

namespace {

sockaddr_in address_of(const std::string& host, int port) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  if (inet_pton(AF_INET, host.c_str(), &a.sin_addr) != 1)
    throw std::runtime_error("video: not an IPv4 address for Janus: " + host);
  return a;
}

}  // namespace

// Where a host gets the stream: the mountpoint's RTP and data ports, and its
// RTCP port (the sender reports).
struct Destination {
  sockaddr_in video{}, data{}, rtcp{};
};

struct Sender::Impl {
  explicit Impl(const SenderSettings& s) : settings(s), encoder(s.vp8) {
    std::vector<std::string> hosts = {s.host};
    hosts.insert(hosts.end(), s.relays.begin(), s.relays.end());
    for (const std::string& host : hosts) {
      Destination d;
      d.video = address_of(host, s.video_port);
      if (s.data_port != 0) d.data = address_of(host, s.data_port);
      d.rtcp = address_of(host, s.video_port + 1);
      destinations.push_back(d);
    }
    stream.payload_type = s.payload_type;
    stream.mtu = s.mtu;
    std::random_device seed;
    stream.ssrc = seed();
    stream.next_seq = static_cast<std::uint16_t>(seed());
    socket = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    rtcp = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    if (socket < 0 || rtcp < 0)
      throw std::runtime_error(std::string("video: no UDP socket for Janus: ") +
                               std::strerror(errno));
  }
  ~Impl() {
    if (socket >= 0) ::close(socket);
    if (rtcp >= 0) ::close(rtcp);
  }

  // Reads what Janus sent back to the RTCP socket: whether a viewer asked for a keyframe.
  bool keyframe_asked() {
    bool asked = false;
    std::uint8_t buf[1500];
    for (;;) {
      const ssize_t n = ::recv(rtcp, buf, sizeof buf, 0);
      if (n <= 0) break;
      asked =
          asks_keyframe(std::span<const std::uint8_t>(buf, static_cast<std::size_t>(n))) || asked;
    }
    return asked;
  }

  bool send_to(const sockaddr_in& to, const std::uint8_t* data, std::size_t n) {
    return ::sendto(socket, data, n, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to) ==
           static_cast<ssize_t>(n);
  }

  SenderSettings settings;
  Vp8Encoder encoder;
  RtpStream stream;
  std::vector<Destination> destinations;  // our Janus first, then the relays
  int socket = -1;
  int rtcp = -1;  // sender reports out, keyframe requests in (the port Janus latches)
  double report_at_ms = 0;
  std::uint32_t packets_sent = 0, octets_sent = 0;
  mutable std::mutex stats_mutex;
  SenderStats stats;
};

Sender::Sender(const SenderSettings& settings) : impl_(std::make_unique<Impl>(settings)) {}

Sender::~Sender() = default;

void Sender::send(const sim::Image& picture, double drawn_unix_ms, std::uint64_t seq) {
  Impl& m = *impl_;
  if (m.keyframe_asked()) {
    keyframe_.store(true);
    std::lock_guard lock(m.stats_mutex);
    ++m.stats.keyframe_requests;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const EncodedFrame frame = m.encoder.encode(picture, keyframe_.exchange(false));
  const double encode_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (frame.bytes.empty()) return;
  const std::uint32_t ts = rtp_timestamp(drawn_unix_ms);
  std::uint64_t packets = 0, bytes = 0, errors = 0;
  // A sender report first and then once a second: Janus learns where to send
  // its viewers' keyframe requests.
  if (drawn_unix_ms - m.report_at_ms >= 1000) {
    m.report_at_ms = drawn_unix_ms;
    const auto sr = sender_report(m.stream.ssrc, drawn_unix_ms, ts, m.packets_sent, m.octets_sent);
    for (const Destination& d : m.destinations)
      if (::sendto(m.rtcp, sr.data(), sr.size(), 0, reinterpret_cast<const sockaddr*>(&d.rtcp),
                   sizeof d.rtcp) != static_cast<ssize_t>(sr.size()))
        ++errors;
  }
  // The counts are the stream's (what one host gets); a datagram any host
  // refuses is an error.
  for (const std::vector<std::uint8_t>& p : packetize_vp8(m.stream, frame.bytes, ts)) {
    bool sent = true;
    for (const Destination& d : m.destinations)
      sent = m.send_to(d.video, p.data(), p.size()) && sent;
    if (sent) {
      ++packets;
      bytes += p.size();
      ++m.packets_sent;
      m.octets_sent += static_cast<std::uint32_t>(p.size() - 13);
    } else {
      ++errors;
    }
  }
  if (m.settings.data_port != 0) {
    const std::string message = nlohmann::json{
        {"type", "frame"},
        {"seq", seq},
        {"rtp", ts},
        {"drawn_unix_ms",
         drawn_unix_ms}}.dump();
    for (const Destination& d : m.destinations)
      if (!m.send_to(d.data, reinterpret_cast<const std::uint8_t*>(message.data()), message.size()))
        ++errors;
  }
  std::lock_guard lock(m.stats_mutex);
  ++m.stats.frames;
  m.stats.keyframes += frame.key ? 1 : 0;
  m.stats.packets += packets;
  m.stats.bytes += bytes;
  m.stats.send_errors += errors;
  m.stats.last_encode_ms = encode_ms;
}

SenderStats Sender::stats() const {
  std::lock_guard lock(impl_->stats_mutex);
  return impl_->stats;
}

}  // namespace crowddrone::server::janus
