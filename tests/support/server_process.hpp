// Runs `crowddrone serve` as a real process on a free loopback port, for the
// integration tests: start, read the port it prints, signal it, wait for it.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

class ServerProcess {
 public:
  /// Starts the server with `--port 0 --db DB` and the extra arguments,
  /// behind `wrapper` (a command such as {"prlimit", "--nofile=128:128"}) if given.
  ServerProcess(const std::filesystem::path& db, const std::vector<std::string>& extra,
                const std::vector<std::string>& wrapper = {}) {
    out_ = db.string() + ".out";
    std::vector<std::string> args = wrapper;
    for (const std::string& a :
         std::vector<std::string>{CROWDDRONE_BIN, "serve", "--port", "0", "--db", db.string()})
      args.push_back(a);
    args.insert(args.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, out_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_addopen(&fa, 2, (out_ + ".err").c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                     0644);
    if (posix_spawnp(&pid_, args[0].c_str(), &fa, nullptr, argv.data(), environ) != 0)
      throw std::runtime_error("cannot start the server");
    posix_spawn_file_actions_destroy(&fa);
    // "Open http://127.0.0.1:PORT/" (or https://).
    const std::string open = "://127.0.0.1:";
    for (int i = 0; i < 500 && port_ == 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      const std::string text = read(out_);
      const auto line = text.find("Open http");
      const auto at = line == std::string::npos ? line : text.find(open, line);
      const auto end = at == std::string::npos ? at : text.find('/', at + open.size());
      if (end != std::string::npos)
        port_ = static_cast<unsigned short>(
            std::stoi(text.substr(at + open.size(), end - at - open.size())));
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        throw std::runtime_error("the server exited: " + read(out_ + ".err"));
      }
    }
    if (port_ == 0) throw std::runtime_error("the server printed no port");
  }
  ~ServerProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  unsigned short port() const { return port_; }
  pid_t pid() const { return pid_; }
  std::string stderr_text() const { return read(out_ + ".err"); }

  /// How long stop() waits for the process to end; far more than a shutdown
  /// takes under the sanitizers (a few seconds at most).
  static constexpr std::chrono::seconds stop_limit{60};

  /// Sends `sig` and waits; returns the exit status (128 + signal if killed).
  /// A server that has not ended after stop_limit has hung: its threads'
  /// stacks go to stderr (gdb, where installed), it is killed, and the result
  /// is -1, which no test takes for a clean stop.
  int stop(int sig) {
    ::kill(pid_, sig);
    int status = 0;
    const auto deadline = std::chrono::steady_clock::now() + stop_limit;
    while (waitpid(pid_, &status, WNOHANG) != pid_) {
      if (std::chrono::steady_clock::now() > deadline) {
        std::fprintf(stderr, "the server (pid %d) did not stop within %lld s of signal %d\n",
                     static_cast<int>(pid_), static_cast<long long>(stop_limit.count()), sig);
        const std::string gdb =
            "gdb -p " + std::to_string(pid_) + " -batch -ex 'thread apply all bt' >&2 2>/dev/null";
        if (std::system(gdb.c_str()) != 0) std::fprintf(stderr, "(no stacks: gdb failed)\n");
        std::fprintf(stderr, "its stderr:\n%s\n", read(out_ + ".err").c_str());
        ::kill(pid_, SIGKILL);
        waitpid(pid_, nullptr, 0);
        pid_ = -1;
        return -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }

 private:
  static std::string read(const std::string& path) {
    std::ifstream in(path);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  pid_t pid_ = -1;
  unsigned short port_ = 0;
  std::string out_;
};
