#include "server/task_pool.h"

#include <algorithm>
#include <exception>
#include <iostream>

namespace surlens::server {

TaskPool::TaskPool(std::string name, int workers, std::size_t max_queued, int max_large)
    : name_(std::move(name)),
      max_queued_(max_queued),
      max_large_(max_large > 0 ? max_large : workers) {
    for (int i = 0; i < workers; ++i) threads_.emplace_back([this] { Loop(); });
}

TaskPool::~TaskPool() {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        accepting_ = false;
        stop_ = true;
    }
    wake_.notify_all();
    for (auto& t : threads_) t.join();
}

bool TaskPool::Submit(std::function<void()> job, bool large) {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        if (!accepting_ || queue_.size() >= max_queued_) return false;
        queue_.push_back({std::move(job), large});
    }
    // Every waiting worker checks: the one that is woken may find only a large job it must leave.
    wake_.notify_all();
    return true;
}

std::deque<TaskPool::Job>::iterator TaskPool::Runnable() {
    if (running_large_ < max_large_) return queue_.begin();
    return std::find_if(queue_.begin(), queue_.end(), [](const Job& j) { return !j.large; });
}

bool TaskPool::Drain(std::chrono::milliseconds wait) {
    std::unique_lock<std::mutex> lock(mutex_);
    accepting_ = false;
    return idle_.wait_for(lock, wait, [this] { return queue_.empty() && running_ == 0; });
}

std::size_t TaskPool::Pending() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return queue_.size() + running_;
}

void TaskPool::Loop() {
    for (;;) {
        Job job;
        {
            std::unique_lock<std::mutex> lock(mutex_);
            wake_.wait(lock,
                       [this] { return (stop_ && queue_.empty()) || Runnable() != queue_.end(); });
            if (queue_.empty()) return;  // stopping and nothing left
            const auto it = Runnable();
            job = std::move(*it);
            queue_.erase(it);
            ++running_;
            if (job.large) ++running_large_;
        }
        try {
            job.run();
        } catch (const std::exception& e) {
            std::cerr << "surlens-server: " << name_ << " job failed: " << e.what() << "\n";
        } catch (...) {
            std::cerr << "surlens-server: " << name_ << " job failed\n";
        }
        {
            std::lock_guard<std::mutex> lock(mutex_);
            --running_;
            if (job.large) --running_large_;
            if (queue_.empty() && running_ == 0) idle_.notify_all();
        }
        if (job.large) wake_.notify_all();  // a large job queued behind it may start
    }
}

}  // namespace surlens::server
