"""wipservo.sim"""
