// A fixed pool of worker threads running parallel-for loops; the calling thread takes part.
#pragma once

#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace surlens {

class ThreadPool {
  public:
    explicit ThreadPool(int threads);  // total threads including the caller; 0: hardware count
    ~ThreadPool();
    ThreadPool(const ThreadPool&) = delete;
    ThreadPool& operator=(const ThreadPool&) = delete;

    int size() const { return static_cast<int>(workers_.size()) + 1; }
    // Calls fn(i) for i in [0, n) across the pool; returns when all are done. One loop at a time:
    // concurrent callers wait their turn. Exceptions from fn are rethrown (the first one).
    void ParallelFor(int n, const std::function<void(int)>& fn);

  private:
    void WorkerLoop();
    void Drain();

    std::vector<std::thread> workers_;
    std::mutex loop_mutex_;  // serialises ParallelFor callers
    std::mutex mutex_;
    std::condition_variable wake_;
    std::condition_variable done_;
    const std::function<void(int)>* fn_ = nullptr;
    int n_ = 0;
    int next_ = 0;
    int active_ = 0;
    unsigned generation_ = 0;
    bool stop_ = false;
    std::exception_ptr error_;
};

}  // namespace surlens
