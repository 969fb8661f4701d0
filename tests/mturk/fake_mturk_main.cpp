// fake_mturk: the MTurk test double as a process, for the SDK check and for
// anyone who wants to point a client at it. Prints one line
// "fake-mturk listening on http://127.0.0.1:PORT" and serves until SIGTERM or
// SIGINT; the workers' side and the faults are on the same port under /_fake/.
#include <signal.h>

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <string>
#include <string_view>

#include "tests/mturk/fake_mturk.hpp"

namespace {

constexpr const char* usage =
    "usage: fake_mturk [--port N] [--access-key ID] [--secret S] [--balance USD]\n"
    "  Serves the MTurk Requester API (in memory, SigV4-checked) on 127.0.0.1:N (N = 0: any\n"
    "  free port) until SIGTERM or SIGINT. Control, unsigned: GET /_fake/state, POST\n"
    "  /_fake/accept {HITId,WorkerId}, /_fake/submit {AssignmentId,Answer?}, /_fake/fail\n"
    "  {Operation,Times,Type,Status,Message?}, /_fake/stall {Operation,Apply}, /_fake/release.\n";

int bad(const std::string& why) {
  std::cerr << "fake_mturk: " << why << "\n" << usage;
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  fake_mturk::Options options;
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::cout << usage;
      return 0;
    }
    if (i + 1 >= argc) return bad("unknown option or missing value: " + std::string(arg));
    const std::string value = argv[++i];
    try {
      if (arg == "--port") {
        const int port = std::stoi(value);
        if (port < 0 || port > 65535) return bad("--port must be 0 to 65535");
        options.port = static_cast<unsigned short>(port);
      } else if (arg == "--access-key") {
        options.access_key_id = value;
      } else if (arg == "--secret") {
        options.secret_access_key = value;
      } else if (arg == "--balance") {
        options.balance_usd = std::stod(value);
      } else {
        return bad("unknown option " + std::string(arg));
      }
    } catch (const std::exception&) {
      return bad("not a number for " + std::string(arg));
    }
  }
  if (options.access_key_id.empty() || options.secret_access_key.empty())
    return bad("the access key and the secret must not be empty");

  // Blocked before the server's thread starts, so that it inherits the mask
  // and sigwait() below is the only place the signals arrive.
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGTERM);
  sigaddset(&stop, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop, nullptr);
  try {
    const fake_mturk::FakeMturk fake(options);
    std::printf("fake-mturk listening on %s\n", fake.endpoint().c_str());
    std::fflush(stdout);
    int sig = 0;
    sigwait(&stop, &sig);
  } catch (const std::exception& e) {
    std::cerr << "fake_mturk: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
