// `auxft serve` (AUXFT_CLI_EXE) as a child process for the API tests: started
// with --port 0 on 127.0.0.1, its port read from the start line within a
// deadline, talked to with httplib::Client, and stopped (SIGTERM, then
// SIGKILL after a deadline) in the destructor, so no test leaves a server
// behind or waits without bound.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <httplib.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace auxft::testing {

class ServeProcess {
 public:
  // Runs `auxft serve --model model --store store --port 0 --threads 1 extra...`.
  ServeProcess(const std::filesystem::path& model, const std::filesystem::path& store,
               const std::vector<std::string>& extra, const std::filesystem::path& log_dir)
      : log_(log_dir / "serve_stderr.txt") {
    std::vector<std::string> args = {AUXFT_CLI_EXE, "serve", "--model", model.string(), "--store", store.string(),
                                     "--port", "0", "--threads", "1"};
    args.insert(args.end(), extra.begin(), extra.end());
    int out[2];
    if (::pipe(out) != 0) throw std::runtime_error("pipe failed");
    pid_ = ::fork();
    if (pid_ == 0) {
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::dup2(out[1], 1);
      const int err = ::open(log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(err, 2);
      ::close(out[0]);
      ::execv(argv[0], argv.data());
      ::_exit(127);
    }
    ::close(out[1]);
    out_fd_ = out[0];
    read_start_lines();
  }
  ~ServeProcess() {
    stop();
    if (out_fd_ >= 0) ::close(out_fd_);
  }
  ServeProcess(const ServeProcess&) = delete;
  ServeProcess& operator=(const ServeProcess&) = delete;

  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  const std::string& start_output() const { return start_output_; }
  std::string stderr_text() const {
    std::ifstream in(log_);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

  httplib::Client client() const {
    httplib::Client c("127.0.0.1", port_);
    c.set_connection_timeout(5, 0);
    c.set_read_timeout(60, 0);
    c.set_write_timeout(60, 0);
    return c;
  }

  // SIGTERM, then SIGKILL when it has not exited within 20 s. The exit code, or -1 when it died of a signal.
  int stop() {
    if (pid_ <= 0) return exit_code_;
    ::kill(pid_, SIGTERM);
    int status = 0;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (::waitpid(pid_, &status, WNOHANG) == 0) {
      if (std::chrono::steady_clock::now() > deadline) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, &status, 0);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    pid_ = -1;
    exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return exit_code_;
  }

 private:
  // Reads stdout until the store line (60 s at most); the port from the first line.
  void read_start_lines() {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (start_output_.find("store: ") == std::string::npos ||
           start_output_.find('\n', start_output_.find("store: ")) == std::string::npos) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      pollfd p{out_fd_, POLLIN, 0};
      if (left.count() <= 0 || ::poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
      char buf[512];
      const ssize_t n = ::read(out_fd_, buf, sizeof buf);
      if (n <= 0) break;
      start_output_.append(buf, static_cast<size_t>(n));
    }
    const std::string key = "listening on http://127.0.0.1:";
    const size_t at = start_output_.find(key);
    if (at == std::string::npos) {
      stop();
      throw std::runtime_error("auxft serve did not start: stdout '" + start_output_ + "', stderr '" + stderr_text() + "'");
    }
    port_ = std::stoi(start_output_.substr(at + key.size()));
  }

  std::filesystem::path log_;
  pid_t pid_ = -1;
  int out_fd_ = -1, port_ = 0, exit_code_ = -1;
  std::string start_output_;
};

}  // namespace auxft::testing
