#include "server/task_pool.h"

#include <exception>
#include <iostream>

namespace surlens::server {

TaskPool::TaskPool(std::string name, int workers, std::size_t max_queued)
    : name_(std::move(name)), max_queued_(max_queued) {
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

bool TaskPool::Submit(std::function<void()> job) {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        if (!accepting_ || queue_.size() >= max_queued_) return false;
        queue_.push_back(std::move(job));
    }
    wake_.notify_one();
    return true;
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
        std::function<void()> job;
        {
            std::unique_lock<std::mutex> lock(mutex_);
            wake_.wait(lock, [this] { return stop_ || !queue_.empty(); });
            if (queue_.empty()) return;  // stopping and nothing left
            job = std::move(queue_.front());
            queue_.pop_front();
            ++running_;
        }
        try {
            job();
        } catch (const std::exception& e) {
            std::cerr << "surlens-server: " << name_ << " job failed: " << e.what() << "\n";
        } catch (...) {
            std::cerr << "surlens-server: " << name_ << " job failed\n";
        }
        {
            std::lock_guard<std::mutex> lock(mutex_);
            --running_;
            if (queue_.empty() && running_ == 0) idle_.notify_all();
        }
    }
}

}  // namespace surlens::server
