"""What acts in the env: the :class:`~agents.acting.base.Agent` protocol, the reference
agents (:mod:`.reference`), the planners as agents (:mod:`.planner_agent`), a trained SB3
policy (:mod:`.ppo_agent`, read from disk by :mod:`.policy_folder`) and the flying of one
episode with any of them (:mod:`.episodes`). Importing it never imports torch or SB3."""
