"""Robot and object assets."""

from tacbpm_tasks.assets.hand import HandSpec, default_hand
from tacbpm_tasks.assets.objects import ObjectSpec, get_object, list_objects

__all__ = ["HandSpec", "ObjectSpec", "default_hand", "get_object", "list_objects"]
