// A bounded pool of worker threads for the daemon's slow work (renders; loads, uploads, meshes),
// so that gRPC and Asio threads never block on it. FIFO across callers; every interactive view has
// at most one job queued or running, so one busy client cannot push the others back by more than
// one frame. Jobs marked large (huge frames) run on at most `max_large` workers at once, so that
// the others stay free for small ones: a small frame never waits behind huge ones.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace surlens::server {

class TaskPool {
  public:
    // `max_large`: workers that may run large jobs at once (0: all of them).
    TaskPool(std::string name, int workers, std::size_t max_queued, int max_large = 0);
    ~TaskPool();  // Stop(0) then join
    TaskPool(const TaskPool&) = delete;
    TaskPool& operator=(const TaskPool&) = delete;

    // False (and the job dropped) when the queue is full or the pool is stopping. Jobs must not
    // throw; exceptions escaping them are logged and swallowed.
    // A large job waits while max_large others run; jobs queued behind it that may run do.
    bool Submit(std::function<void()> job, bool large = false);

    // Stops accepting jobs and waits until the queued and running ones are done, at most `wait`.
    // Returns true when the pool drained in time.
    bool Drain(std::chrono::milliseconds wait);

    std::size_t Pending() const;  // queued + running

  private:
    struct Job {
        std::function<void()> run;
        bool large = false;
    };
    void Loop();
    // The first queued job a worker may start now (queue_.end() when none); mutex_ held.
    std::deque<Job>::iterator Runnable();

    std::string name_;
    std::size_t max_queued_;
    mutable std::mutex mutex_;
    std::condition_variable wake_, idle_;
    std::deque<Job> queue_;
    std::size_t running_ = 0;
    int max_large_;
    int running_large_ = 0;
    bool accepting_ = true;
    bool stop_ = false;
    std::vector<std::thread> threads_;
};

}  // namespace surlens::server
