"""wipservo.vision"""
