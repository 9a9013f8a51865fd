"""MDP terms: observations, rewards, curriculum, grasp cache, quaternion helpers."""
