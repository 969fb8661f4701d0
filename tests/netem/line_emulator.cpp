// line_emulator: a network line in user space, for the tests that put the
// server behind a home or mobile connection. The test machines' kernel has no
// sch_netem (`tc qdisc add ... netem` says "Specified qdisc kind is unknown"),
// so the line is emulated here instead: iptables sends each packet of the
// server's connections to one of two NFQUEUE queues, one per direction
// (scripts/netem sets that up inside a network namespace of its own, on its
// loopback only, as the packets come in: it says why not as they go out), and
// this program holds each packet's verdict until the line would have delivered
// it, or drops it.
//
// Per direction the line is what `tc netem delay D J loss L rate R limit B`
// would be: a packet is lost with probability L (a PRNG seeded by --seed, one
// stream per direction); else it joins a FIFO serializer of rate R, where it
// occupies len * 8 / R seconds, and is dropped (tail drop) if it would wait
// there longer than B milliseconds before its turn (the bounded buffer of a
// home router); once serialized it travels D plus a jitter sample (normal with
// standard deviation J, or uniform with the same deviation), and is never let
// out before the packet ahead of it in its direction (no reordering). The
// verdict NF_ACCEPT is issued at that time, by packet id, from one thread: a
// poll() over the queues' netlink socket, a timerfd (CLOCK_MONOTONIC) armed at
// the earliest release, and a signalfd for SIGTERM and SIGINT, upon which the
// packets still held are let through and --stats FILE gets the counters as JSON.
//
// The kernel segments a GSO packet before it queues it (the queue has no
// NFQA_CFG_F_GSO), so the packets seen are at most the interface's MTU: on lo,
// 1500 once scripts/netem has set it, so that the serializer works at the
// grain of a real line.
//
//   line_emulator [--profile good|home|poor|none] [--down-queue N] [--up-queue M]
//                 [--down-delay-ms D] [--down-jitter-ms J] [--down-loss L]
//                 [--down-rate-mbit R] [--down-buffer-ms B] [--up-...]
//                 [--jitter-dist normal|uniform] [--seed S] [--stats FILE]
//
// It prints "line_emulator: ready" on stdout once both queues are bound.
#include <arpa/inet.h>
#include <dirent.h>
#include <libnetfilter_queue/libnetfilter_queue.h>
#include <linux/netfilter.h>
#include <poll.h>
#include <signal.h>
#include <sys/signalfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/timerfd.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <deque>
#include <optional>
#include <random>
#include <string>
#include <string_view>

namespace {

constexpr const char* usage =
    "usage: line_emulator [--profile NAME] [--down-queue N] [--up-queue M]\n"
    "                     [--down-delay-ms D] [--down-jitter-ms J] [--down-loss L]\n"
    "                     [--down-rate-mbit R] [--down-buffer-ms B]\n"
    "                     [--up-delay-ms D] [--up-jitter-ms J] [--up-loss L]\n"
    "                     [--up-rate-mbit R] [--up-buffer-ms B]\n"
    "                     [--jitter-dist normal|uniform] [--seed S] [--stats FILE]\n"
    "  Holds or drops the packets of NFQUEUE queues N (down: from the server, default 0)\n"
    "  and M (up: to the server, default 1) as a line would. Profiles (RTT split half\n"
    "  each way; set first, then the options above override them):\n"
    "    good  RTT 20 ms, jitter 1 ms, no loss, down 50 / up 10 Mbit/s, buffer 200 ms\n"
    "    home  RTT 80 ms, jitter 4 ms, loss 0.5%, down 10 / up 2 Mbit/s, buffer 200 ms\n"
    "    poor  RTT 200 ms, jitter 15 ms, loss 2%, down 3 / up 1 Mbit/s, buffer 200 ms\n"
    "    none  nothing: every packet accepted at once (the default)\n"
    "  L is a fraction (0.005) or a percentage (0.5%); R = 0: no rate limit. Prints\n"
    "  \"line_emulator: ready\" once bound; on SIGTERM or SIGINT lets the held packets\n"
    "  through, writes the counters to FILE (JSON) and exits.\n";

// One direction's line, as the options and the profiles give it.
struct Line {
  double delay_ms = 0;
  double jitter_ms = 0;
  double loss = 0;       // a probability
  double rate_mbit = 0;  // 0: unlimited
  double buffer_ms = 200;
};

struct Profile {
  std::string_view name;
  Line down;
  Line up;
};

// The study's lines.
constexpr std::array<Profile, 4> profiles = {{
    {"good", {10, 1, 0, 50, 200}, {10, 1, 0, 10, 200}},
    {"home", {40, 4, 0.005, 10, 200}, {40, 4, 0.005, 2, 200}},
    {"poor", {100, 15, 0.02, 3, 200}, {100, 15, 0.02, 1, 200}},
    {"none", {0, 0, 0, 0, 200}, {0, 0, 0, 0, 200}},
}};

struct Stats {
  std::uint64_t packets = 0;  // every packet the queue gave us
  std::uint64_t bytes = 0;
  std::uint64_t dropped_loss = 0;
  std::uint64_t dropped_full = 0;
  double max_queue_ms = 0;  // the longest wait in the serializer of a packet let through
  std::uint64_t max_packet_bytes = 0;
};

enum class JitterDist { normal, uniform };

struct Held {
  std::uint32_t id;
  std::int64_t release_ns;
};

struct Direction {
  const char* name = "";
  int queue = 0;
  Line line;
  JitterDist jitter = JitterDist::normal;
  nfq_q_handle* handle = nullptr;
  std::mt19937_64 rng;
  std::int64_t serializer_free_ns = 0;  // when the serializer finishes what it holds
  std::int64_t last_release_ns = 0;     // the release of the previous packet (no reordering)
  std::deque<Held> held;                // by release time, since releases never go backwards
  Stats stats;
};

struct Options {
  Direction down;
  Direction up;
  std::uint64_t seed = 1;
  std::string profile = "none";
  std::string stats_file;
};

std::int64_t now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return std::int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

std::int64_t ms_to_ns(double ms) { return std::llround(ms * 1e6); }

// Says what is wrong with the options (the parts of one message) and returns 2.
template <class... Parts>
int bad(const Parts&... parts) {
  std::string why;
  ((why += parts), ...);
  std::fprintf(stderr, "line_emulator: %s (--help: the usage)\n", why.c_str());
  return 2;
}

// A finite number >= 0, the whole of text (a trailing '%' when percent is allowed).
std::optional<double> parse_number(std::string text, bool percent) {
  double scale = 1;
  if (percent && !text.empty() && text.back() == '%') {
    text.pop_back();
    scale = 0.01;
  }
  if (text.empty()) return std::nullopt;
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(text.c_str(), &end);
  if (errno != 0 || *end != '\0' || !std::isfinite(v) || v < 0) return std::nullopt;
  return v * scale;
}

// Parses argv into options; returns the exit status on an error or --help.
std::optional<int> parse(int argc, char** argv, Options& o) {
  // The profile first, so that the other options override it wherever they stand.
  for (int i = 1; i + 1 < argc; ++i)
    if (std::string_view(argv[i]) == "--profile") o.profile = argv[i + 1];
  const auto profile = std::find_if(profiles.begin(), profiles.end(),
                                    [&](const Profile& p) { return p.name == o.profile; });
  if (profile == profiles.end()) return bad("unknown profile '", o.profile, "'");
  o.down.line = profile->down;
  o.up.line = profile->up;

  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::fputs(usage, stdout);
      return 0;
    }
    if (i + 1 >= argc) return bad("unknown option or missing value: ", arg);
    const std::string value = argv[++i];
    if (arg == "--profile") continue;
    if (arg == "--stats") {
      o.stats_file = value;
      continue;
    }
    if (arg == "--jitter-dist") {
      if (value == "normal")
        o.down.jitter = o.up.jitter = JitterDist::normal;
      else if (value == "uniform")
        o.down.jitter = o.up.jitter = JitterDist::uniform;
      else
        return bad("--jitter-dist is normal or uniform, not '", value, "'");
      continue;
    }
    const std::optional<double> number = parse_number(value, arg.ends_with("-loss"));
    if (!number) return bad("not a number >= 0 for ", arg, ": '", value, "'");
    if (arg == "--seed") {
      o.seed = static_cast<std::uint64_t>(*number);
      continue;
    }
    Direction* d = arg.starts_with("--down-") ? &o.down
                   : arg.starts_with("--up-") ? &o.up
                                              : nullptr;
    if (d == nullptr) return bad("unknown option ", arg);
    const std::string field = arg.substr(d == &o.down ? 7 : 5);
    if (field == "queue") {
      if (*number > 65535 || *number != std::floor(*number))
        return bad(arg, " is a queue number, 0 to 65535");
      d->queue = static_cast<int>(*number);
    } else if (field == "delay-ms") {
      d->line.delay_ms = *number;
    } else if (field == "jitter-ms") {
      d->line.jitter_ms = *number;
    } else if (field == "loss") {
      if (*number > 1) return bad(arg, " is a fraction (0.005) or a percentage (0.5%)");
      d->line.loss = *number;
    } else if (field == "rate-mbit") {
      d->line.rate_mbit = *number;
    } else if (field == "buffer-ms") {
      d->line.buffer_ms = *number;
    } else {
      return bad("unknown option ", arg);
    }
  }
  if (o.down.queue == o.up.queue) return bad("--down-queue and --up-queue must differ");
  return std::nullopt;
}

// The packet's length from its IP header (the queue copies only the first bytes).
std::uint64_t packet_length(nfq_data* nfa) {
  unsigned char* data = nullptr;
  const int copied = nfq_get_payload(nfa, &data);
  if (copied >= 20 && (data[0] >> 4) == 4) return (data[2] << 8) | data[3];
  if (copied >= 40 && (data[0] >> 4) == 6) return 40 + ((data[4] << 8) | data[5]);
  return copied > 0 ? static_cast<std::uint64_t>(copied) : 0;
}

void verdict(Direction& d, std::uint32_t id, std::uint32_t what) {
  if (nfq_set_verdict(d.handle, id, what, 0, nullptr) < 0)
    std::fprintf(stderr, "line_emulator: %s: verdict for packet %u: %s\n", d.name, id,
                 std::strerror(errno));
}

// Whether this direction's line loses the packet, and when it lets it out if not.
int on_packet(nfq_q_handle*, nfgenmsg*, nfq_data* nfa, void* data) {
  auto& d = *static_cast<Direction*>(data);
  const nfqnl_msg_packet_hdr* header = nfq_get_msg_packet_hdr(nfa);
  if (header == nullptr) return 0;
  const std::uint32_t id = ntohl(header->packet_id);
  const std::uint64_t len = packet_length(nfa);
  const std::int64_t now = now_ns();
  Stats& s = d.stats;
  ++s.packets;
  s.bytes += len;
  s.max_packet_bytes = std::max(s.max_packet_bytes, len);
  const Line& line = d.line;

  if (line.loss > 0 && std::uniform_real_distribution<double>(0, 1)(d.rng) < line.loss) {
    ++s.dropped_loss;
    verdict(d, id, NF_DROP);
    return 0;
  }
  const std::int64_t start = std::max(now, d.serializer_free_ns);
  if (line.rate_mbit > 0) {
    if (start - now > ms_to_ns(line.buffer_ms)) {
      ++s.dropped_full;
      verdict(d, id, NF_DROP);
      return 0;
    }
    s.max_queue_ms = std::max(s.max_queue_ms, static_cast<double>(start - now) / 1e6);
    d.serializer_free_ns = start + std::llround(static_cast<double>(len) * 8e3 / line.rate_mbit);
  } else {
    d.serializer_free_ns = now;
  }
  double travel_ms = line.delay_ms;
  if (line.jitter_ms > 0) {
    if (d.jitter == JitterDist::normal)
      travel_ms += std::normal_distribution<double>(0, line.jitter_ms)(d.rng);
    else
      travel_ms += std::uniform_real_distribution<double>(-std::sqrt(3.0) * line.jitter_ms,
                                                          std::sqrt(3.0) * line.jitter_ms)(d.rng);
  }
  const std::int64_t release =
      std::max(d.serializer_free_ns + ms_to_ns(std::max(travel_ms, 0.0)), d.last_release_ns);
  d.last_release_ns = release;
  d.held.push_back({id, release});
  return 0;
}

// Lets out the packets whose time has come (all of them with until = INT64_MAX).
void release_due(Direction& d, std::int64_t until) {
  while (!d.held.empty() && d.held.front().release_ns <= until) {
    verdict(d, d.held.front().id, NF_ACCEPT);
    d.held.pop_front();
  }
}

void arm(int timer, const Direction& down, const Direction& up) {
  std::int64_t next = INT64_MAX;
  if (!down.held.empty()) next = std::min(next, down.held.front().release_ns);
  if (!up.held.empty()) next = std::min(next, up.held.front().release_ns);
  itimerspec spec{};  // all zero: disarmed
  if (next != INT64_MAX) {
    next = std::max<std::int64_t>(next, 1);  // zero would disarm it
    spec.it_value.tv_sec = next / 1'000'000'000;
    spec.it_value.tv_nsec = next % 1'000'000'000;
  }
  timerfd_settime(timer, TFD_TIMER_ABSTIME, &spec, nullptr);
}

void write_stats_direction(std::FILE* f, const Direction& d) {
  const Stats& s = d.stats;
  std::fprintf(f,
               "  \"%s\": {\"queue\": %d, \"packets\": %llu, \"bytes\": %llu, "
               "\"dropped_loss\": %llu, \"dropped_full\": %llu, \"max_queue_ms\": %.3f, "
               "\"max_packet_bytes\": %llu}",
               d.name, d.queue, static_cast<unsigned long long>(s.packets),
               static_cast<unsigned long long>(s.bytes),
               static_cast<unsigned long long>(s.dropped_loss),
               static_cast<unsigned long long>(s.dropped_full), s.max_queue_ms,
               static_cast<unsigned long long>(s.max_packet_bytes));
}

// The counters as JSON, written to FILE.tmp and renamed, so a reader never sees half of it.
bool write_stats(const Options& o) {
  const std::string tmp = o.stats_file + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "w");
  if (f == nullptr) return false;
  std::fprintf(f, "{\n  \"profile\": \"%s\",\n  \"seed\": %llu,\n", o.profile.c_str(),
               static_cast<unsigned long long>(o.seed));
  write_stats_direction(f, o.down);
  std::fputs(",\n", f);
  write_stats_direction(f, o.up);
  std::fputs("\n}\n", f);
  const bool ok = std::fclose(f) == 0;
  return ok && std::rename(tmp.c_str(), o.stats_file.c_str()) == 0;
}

// Which network namespace this is: a name of `ip netns` (the way `ip netns identify` finds
// it), the host's, or only its inode.
std::string namespace_of_self() {
  struct stat self {};
  if (stat("/proc/self/ns/net", &self) != 0) return "in an unknown network namespace";
  const std::string inode = "net:[" + std::to_string(self.st_ino) + "]";
  if (DIR* dir = opendir("/run/netns")) {
    std::string name;
    while (const dirent* e = readdir(dir)) {
      struct stat other {};
      const std::string path = std::string("/run/netns/") + e->d_name;
      if (e->d_name[0] != '.' && stat(path.c_str(), &other) == 0 && other.st_ino == self.st_ino &&
          other.st_dev == self.st_dev)
        name = e->d_name;
    }
    closedir(dir);
    if (!name.empty()) return "inside network namespace " + name + " (" + inode + ")";
  }
  struct stat init {};
  if (stat("/proc/1/ns/net", &init) == 0)
    return init.st_ino == self.st_ino
               ? "in the host's network namespace, not inside one (" + inode + ")"
               : "inside an unnamed network namespace (" + inode + ")";
  return "in network namespace " + inode + " (no name under /run/netns)";
}

// Why a queue could not be bound, with what usually explains it.
int cannot_bind(const Direction& d, int error) {
  std::fprintf(stderr,
               "line_emulator: cannot bind NFQUEUE queue %d (%s): %s; running as %s, %s. "
               "Binding needs CAP_NET_ADMIN, and a queue no other process holds.\n",
               d.queue, d.name, std::strerror(error),
               geteuid() == 0 ? "root" : ("uid " + std::to_string(geteuid())).c_str(),
               namespace_of_self().c_str());
  return 1;
}

void describe(const Direction& d) {
  const Line& l = d.line;
  char rate[32] = "unlimited";
  if (l.rate_mbit > 0) std::snprintf(rate, sizeof rate, "%g Mbit/s", l.rate_mbit);
  std::fprintf(stderr,
               "line_emulator: %s (queue %d): delay %g ms, jitter %g ms (%s), loss %g%%, "
               "rate %s, buffer %g ms\n",
               d.name, d.queue, l.delay_ms, l.jitter_ms,
               d.jitter == JitterDist::normal ? "normal" : "uniform", l.loss * 100, rate,
               l.buffer_ms);
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  o.down.queue = 0;
  o.up.queue = 1;
  if (const std::optional<int> status = parse(argc, argv, o)) return *status;
  o.down.name = "down";
  o.up.name = "up";
  o.down.rng.seed(o.seed * 2);
  o.up.rng.seed(o.seed * 2 + 1);

  // The signals arrive through a descriptor, in the loop, never in the middle of it.
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGTERM);
  sigaddset(&stop, SIGINT);
  sigprocmask(SIG_BLOCK, &stop, nullptr);
  const int signals = signalfd(-1, &stop, SFD_CLOEXEC);
  const int timer = timerfd_create(CLOCK_MONOTONIC, TFD_CLOEXEC | TFD_NONBLOCK);
  if (signals < 0 || timer < 0) {
    std::fprintf(stderr, "line_emulator: signalfd/timerfd: %s\n", std::strerror(errno));
    return 1;
  }

  nfq_handle* h = nfq_open();
  if (h == nullptr) return cannot_bind(o.down, errno);
  for (Direction* d : {&o.down, &o.up}) {
    errno = 0;
    d->handle = nfq_create_queue(h, static_cast<std::uint16_t>(d->queue), on_packet, d);
    if (d->handle == nullptr) return cannot_bind(*d, errno);
    // The IP header is all we read (for the length); the queue may hold 10,000 packets
    // (the 200 ms of a 50 Mbit/s line are 850), and drops beyond that (no fail-open).
    if (nfq_set_mode(d->handle, NFQNL_COPY_PACKET, 64) < 0 ||
        nfq_set_queue_maxlen(d->handle, 10000) < 0 ||
        nfq_set_queue_flags(d->handle, NFQA_CFG_F_FAIL_OPEN, 0) < 0)
      return cannot_bind(*d, errno);
    describe(*d);
  }
  const int fd = nfq_fd(h);
  // Room for bursts: a message lost here (ENOBUFS) is a packet held forever.
  nfnl_rcvbufsiz(nfq_nfnlh(h), 8 << 20);
  std::fputs("line_emulator: ready\n", stdout);
  std::fflush(stdout);

  std::uint64_t overruns = 0;
  alignas(8) static char buf[1 << 16];
  for (;;) {
    arm(timer, o.down, o.up);
    std::array<pollfd, 3> fds = {{{fd, POLLIN, 0}, {timer, POLLIN, 0}, {signals, POLLIN, 0}}};
    if (poll(fds.data(), fds.size(), -1) < 0) {
      if (errno == EINTR) continue;
      std::fprintf(stderr, "line_emulator: poll: %s\n", std::strerror(errno));
      break;
    }
    if (fds[2].revents != 0) break;
    if (fds[1].revents != 0) {
      std::uint64_t expirations = 0;
      [[maybe_unused]] const ssize_t n = read(timer, &expirations, sizeof expirations);
    }
    if (fds[0].revents != 0) {
      // A bounded batch, so that the releases due meanwhile are not kept waiting.
      for (int i = 0; i < 256; ++i) {
        const ssize_t n = recv(fd, buf, sizeof buf, MSG_DONTWAIT);
        if (n > 0) {
          nfq_handle_packet(h, buf, static_cast<int>(n));
        } else if (n < 0 && errno == ENOBUFS) {
          if (overruns++ == 0)
            std::fprintf(stderr, "line_emulator: the netlink socket overran (ENOBUFS)\n");
        } else {
          break;
        }
      }
    }
    const std::int64_t now = now_ns();
    release_due(o.down, now);
    release_due(o.up, now);
  }

  release_due(o.down, INT64_MAX);
  release_due(o.up, INT64_MAX);
  if (overruns > 0)
    std::fprintf(stderr, "line_emulator: %llu netlink overruns\n",
                 static_cast<unsigned long long>(overruns));
  int status = 0;
  if (!o.stats_file.empty() && !write_stats(o)) {
    std::fprintf(stderr, "line_emulator: cannot write %s: %s\n", o.stats_file.c_str(),
                 std::strerror(errno));
    status = 1;
  }
  nfq_destroy_queue(o.down.handle);
  nfq_destroy_queue(o.up.handle);
  nfq_close(h);
  return status;
}
