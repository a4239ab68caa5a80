# Makefile of the generated steering law "@LAW@" (qpsteer @VERSION@).
# make: ./main (one step) and ./bench; make lib: the shared library lib@PREFIX@steer.so.
CC ?= cc
CFLAGS ?= -O2
CFLAGS += -std=c99 -ffp-contract=off -fPIC
LDLIBS += -lm
SOURCES = @SOURCES@
HEADERS = @HEADERS@
OBJECTS = $(SOURCES:.c=.o)

all: main bench

%.o: %.c $(HEADERS)
	$(CC) $(CFLAGS) -c -o $@ $<

main: main.o $(OBJECTS)
	$(CC) $(CFLAGS) -o $@ main.o $(OBJECTS) $(LDLIBS)

bench: bench.o $(OBJECTS)
	$(CC) $(CFLAGS) -o $@ bench.o $(OBJECTS) $(LDLIBS)

lib: lib@PREFIX@steer.so

lib@PREFIX@steer.so: $(OBJECTS)
	$(CC) $(CFLAGS) -shared -o $@ $(OBJECTS) $(LDLIBS)

clean:
	rm -f main bench main.o bench.o $(OBJECTS) lib@PREFIX@steer.so

.PHONY: all lib clean
