class ControlModel: from_env = classmethod(lambda cls, env: NotImplemented)
